// millsim's run viewer: plays the frames embedded in the report (no network, no
// library). The data (window.MILLSIM_VIEW) is quantised: positions and radii as
// 16-bit fractions of the scene's box and largest radius, speed and damage as 8-bit
// fractions of their largest values, materials as indices (report.py, _viewer_data).
(function () {
  "use strict";
  const D = window.MILLSIM_VIEW;
  if (!D) return;
  function bytes(b64) {
    const s = atob(b64), a = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
    return a;
  }
  const X = new Uint16Array(bytes(D.x).buffer), R = new Uint16Array(bytes(D.r).buffer);
  const S = bytes(D.s), M = bytes(D.m), DM = bytes(D.d);
  const start = [0];
  for (const n of D.n) start.push(start[start.length - 1] + n);
  const canvas = document.getElementById("mv-canvas"), ctx = canvas.getContext("2d");
  const plot = document.getElementById("mv-series"), pctx = plot.getContext("2d");
  const slider = document.getElementById("mv-frame"), play = document.getElementById("mv-play");
  const speedSel = document.getElementById("mv-speed"), colorSel = document.getElementById("mv-color");
  const legend = document.getElementById("mv-legend"), label = document.getElementById("mv-time");
  slider.max = String(D.n.length - 1);
  const [x0, y0, x1, y1] = D.box, span = Math.max(x1 - x0, y1 - y0);
  const MATERIAL_COLORS = D.material_colors;
  function ramp(t) {  // viridis-like: dark blue, teal, yellow
    const stops = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
    const u = Math.min(Math.max(t, 0), 1) * (stops.length - 1), k = Math.min(Math.floor(u), stops.length - 2);
    const f = u - k, a = stops[k], b = stops[k + 1];
    return `rgb(${Math.round(a[0] + f * (b[0] - a[0]))},${Math.round(a[1] + f * (b[1] - a[1]))},${Math.round(a[2] + f * (b[2] - a[2]))})`;
  }
  const SCALES = {speed: [D.vmax, "m/s"], size: [2 * D.rmax, "m"], damage: [D.dmax, "J/kg"]};
  function drawLegend() {
    const by = colorSel.value;
    if (by === "material") {
      legend.innerHTML = D.materials.map((name, k) => !D.present[k] ? "" :
        `<span class="mv-key"><i style="background:${MATERIAL_COLORS[k]}"></i>${name}</span>`).join(" ");
    } else {
      const [top, unit] = SCALES[by];
      const cells = [0, 0.25, 0.5, 0.75, 1].map(t =>
        `<span class="mv-key"><i style="background:${ramp(t)}"></i>${(t * top).toPrecision(3)}</span>`);
      legend.innerHTML = `${by} [${unit}]: ` + cells.join(" ");
    }
  }
  function toPx(x, y) {
    const pad = 10, s = (canvas.width - 2 * pad) / span;
    return [pad + (x - x0) * s, canvas.height - pad - (y - y0) * s, s];
  }
  const PALETTE = Array.from({length: 256}, (_, q) => ramp(q / 255));
  function drawFrame(k) {
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    const by = colorSel.value;
    // one arc and fill a particle (faster in Chromium's software drawing than one path
    // a colour: benchmarks/bench_report.py), colours from a 256-entry palette
    const [ox, oy, s] = toPx(x0, y0), f = span * s / 65535, fr = D.rmax * s / 65535;
    for (let i = start[k]; i < start[k + 1]; i++) {
      const q = by === "material" ? M[i] : by === "speed" ? S[i] : by === "damage" ? DM[i]
        : R[i] >> 8;
      ctx.fillStyle = by === "material" ? MATERIAL_COLORS[q] : PALETTE[q];
      ctx.beginPath();
      ctx.arc(ox + X[2 * i] * f, oy - X[2 * i + 1] * f, Math.max(R[i] * fr, 0.5), 0, 2 * Math.PI);
      ctx.fill();
    }
    ctx.strokeStyle = "#333";
    ctx.lineWidth = 1.2;
    D.walls.forEach((w, j) => {
      const a = D.wall_angle[k][j], c = Math.cos(a), s = Math.sin(a);
      ctx.beginPath();
      w.local.forEach(([u, v], q) => {
        const [px, py] = toPx(w.center[0] + c * u - s * v, w.center[1] + s * u + c * v);
        if (q === 0) ctx.moveTo(px, py); else ctx.lineTo(px, py);
      });
      ctx.closePath();
      ctx.stroke();
    });
    label.textContent = `frame ${k + 1} of ${D.n.length}, t = ${D.t[k].toFixed(3)} s, ${D.n[k]} particles`;
    drawSeries(D.t[k]);
  }
  function drawSeries(t) {
    const ser = D.series, w = plot.width, h = plot.height, pad = 30;
    pctx.fillStyle = "#fff";
    pctx.fillRect(0, 0, w, h);
    if (!ser || !ser.time.length) return;
    const t0 = ser.time[0], t1 = ser.time[ser.time.length - 1] || 1;
    const vals = ser.value.filter(Number.isFinite);
    const lo = Math.min(...vals, 0), hi = Math.max(...vals, 1e-12);
    const fx = u => pad + (u - t0) / Math.max(t1 - t0, 1e-12) * (w - 2 * pad);
    const fy = v => h - pad / 2 - (v - lo) / Math.max(hi - lo, 1e-12) * (h - pad);
    pctx.strokeStyle = "#1f77b4";
    pctx.beginPath();
    ser.time.forEach((u, q) => {
      const v = ser.value[q];
      if (!Number.isFinite(v)) return;
      if (q === 0) pctx.moveTo(fx(u), fy(v)); else pctx.lineTo(fx(u), fy(v));
    });
    pctx.stroke();
    pctx.strokeStyle = "#d62728";
    pctx.beginPath();
    pctx.moveTo(fx(t), 0);
    pctx.lineTo(fx(t), h);
    pctx.stroke();
    pctx.fillStyle = "#222";
    pctx.font = "11px sans-serif";
    pctx.fillText(`${ser.name} (${lo.toPrecision(3)} to ${hi.toPrecision(3)})`, pad, 12);
  }
  let timer = null;
  function step() {
    const k = (Number(slider.value) + 1) % D.n.length;
    slider.value = String(k);
    drawFrame(k);
  }
  function setPlaying(on) {
    if (timer) { clearInterval(timer); timer = null; }
    if (on) timer = setInterval(step, 1000 / Number(speedSel.value));
    play.textContent = on ? "pause" : "play";
  }
  play.addEventListener("click", () => setPlaying(!timer));
  speedSel.addEventListener("change", () => { if (timer) setPlaying(true); });
  slider.addEventListener("input", () => drawFrame(Number(slider.value)));
  colorSel.addEventListener("change", () => { drawLegend(); drawFrame(Number(slider.value)); });
  drawLegend();
  drawFrame(0);
})();
