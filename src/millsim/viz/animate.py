"""Animation of a run's frames: MP4 through imageio-ffmpeg (it ships its own ffmpeg),
GIF as fallback (or when the file name ends in .gif)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from millsim.io.results import load  # noqa: E402
from millsim.viz.plot import draw_frame, material_legend  # noqa: E402


def render_frames(
    run_dir: str | Path, size_px: int = 480, stride: int = 1, progress=None, color_by: str = "speed"
):
    """Yield RGB images (H, W, 3) uint8 of the frames, particles coloured by speed (one
    scale for all frames), size or material (by name, with a legend of names)."""
    res = load(run_dir)
    frames = list(range(0, len(res.frames), stride))
    vmax = None
    if color_by == "speed":
        vmax = (
            max(float(np.hypot(*res.frames[k].velocities.T).max(initial=0.0)) for k in frames)
            or 1.0
        )
    elif color_by == "size":
        vmax = max(float(2 * res.frames[k].radii.max(initial=0.0)) for k in frames) or 1.0
    present = (
        {m for k in frames for m in res.frames[k].materials} if color_by == "material" else set()
    )
    dpi = 100
    for n, k in enumerate(frames):
        fr = res.frames[k]
        fig, ax = plt.subplots(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
        draw_frame(ax, res, fr, color_by, vmax)
        if color_by == "material":
            material_legend(ax, res, present)
        ax.set_title(f"t = {fr.time:.3f} s", fontsize=9)
        fig.tight_layout()
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        plt.close(fig)
        if progress is not None:
            progress(n + 1, len(frames))
        yield img


def animate(
    run_dir: str | Path,
    out: str | Path | None = None,
    fps: int = 20,
    size_px: int = 480,
    stride: int = 1,
    progress=None,
    color_by: str = "speed",
) -> Path:
    """Write the animation; MP4 unless ``out`` ends in .gif or no encoder is found."""
    import imageio.v2 as imageio

    out = Path(out) if out else Path(run_dir) / "animation.mp4"
    images = list(render_frames(run_dir, size_px, stride, progress, color_by))
    if out.suffix.lower() != ".gif":
        try:
            import imageio_ffmpeg  # noqa: F401

            # even frame size for yuv420p
            h, w = images[0].shape[:2]
            images = [im[: h - h % 2, : w - w % 2] for im in images]
            imageio.mimwrite(
                out,
                images,
                fps=fps,
                codec="libx264",
                macro_block_size=1,
                output_params=["-pix_fmt", "yuv420p"],
            )
            return out
        except (ImportError, OSError, RuntimeError):
            out = out.with_suffix(".gif")
    imageio.mimwrite(out, images, duration=1.0 / fps, loop=0)
    return out
