"""Two runs side by side: each shared figure with its difference and whether that
difference exceeds the two runs' combined uncertainty (``millsim compare A B``).

A figure with a standard error in both summaries (``<name>_stderr``, docs/mill.md) is
compared against z = 1.96 √(se_A² + se_B²), the half-width of the 95 % interval of the
difference of two independent estimates: a difference beyond it is "significant".
Figures without an error in either run are listed with their difference only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from millsim.errors import ResultsError
from millsim.io.jsonfile import read_json

Z95 = 1.959963984540054  # the 97.5 % quantile of the standard normal

# summary entries that describe how a run ran, not what it measured
_NOT_FIGURES = {
    "status",
    "error",
    "warnings",
    "undefined",
    "settled_charge",
    "steps",
    "wall_time_s",
    "particle_steps_per_s",
    "event_time_s",
    "mean_iterations",
    "max_iterations",
    "unconverged_steps",
    "rebuilds",
    "dt",
    "skin_m",
    "expected_speed_m_s",
    "contact_time_s",
    "power_W_independent",
}


@dataclass
class Difference:
    """One figure of two runs: their values and errors, B − A and its 95 % half-width
    (NaN without errors), and whether |B − A| exceeds it (None: not known)."""

    name: str
    a: float
    a_stderr: float
    b: float
    b_stderr: float
    diff: float
    ci95: float
    significant: bool | None


def read_summary(directory: str | Path) -> dict:
    """A run folder's summary.json (a run of ``millsim run`` or a sweep's case folder)."""
    path = Path(directory) / "summary.json"
    if not Path(directory).is_dir():
        raise ResultsError(
            f"{directory}: not a folder; give two run folders (--out of "
            "millsim run, or a sweep's cases/<case>)"
        )
    try:
        summary = read_json(path)
    except FileNotFoundError:
        raise ResultsError(
            f"{directory}: no summary.json here: not a run folder, or its run has not ended"
        ) from None
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{path}: cannot be read ({str(exc)[:120]})") from None
    if not isinstance(summary, dict):
        raise ResultsError(f"{path}: not a millsim summary")
    return summary


def _number(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    return float(v)


def compare(a: str | Path, b: str | Path) -> list[Difference]:
    """Every figure both runs' summaries give (numbers; not their errors or run
    bookkeeping), in the first run's order."""
    sa, sb = read_summary(a), read_summary(b)
    out = []
    for name, va in sa.items():
        if name in _NOT_FIGURES or name.endswith("_stderr") or name not in sb:
            continue
        x, y = _number(va), _number(sb[name])
        if x is None or y is None:
            continue
        ea = _number(sa.get(f"{name}_stderr"))
        eb = _number(sb.get(f"{name}_stderr"))
        ea = math.nan if ea is None else ea
        eb = math.nan if eb is None else eb
        half = Z95 * math.hypot(ea, eb)
        sig = None if not math.isfinite(half) else abs(y - x) > half
        out.append(Difference(name, x, ea, y, eb, y - x, half, sig))
    return out


def format_table(rows: list[Difference], a: str, b: str) -> str:
    """The comparison for people: one line a figure, the significant ones marked."""

    def num(v: float, se: float = math.nan) -> str:
        text = f"{v:.4g}"
        return text if not math.isfinite(se) else f"{text} ± {se:.2g}"

    lines = [f"A = {a}", f"B = {b}"]
    for name, path in (("A", a), ("B", b)):
        rough = [w for w in read_summary(path).get("warnings", []) if "errors are rough" in w]
        if rough:
            lines.append(
                f"note: {name}: {rough[0]}; a difference may be within the "
                "runs' true uncertainty though marked DIFFERENT"
            )
    lines.append(f"{'figure':32} {'A':>20} {'B':>20} {'B − A':>22}  95 % of B − A  verdict")
    for r in rows:
        rel = f" ({100 * r.diff / r.a:+.1f} %)" if r.a else ""
        verdict = {
            True: "DIFFERENT (beyond the uncertainty)",
            False: "within the uncertainty",
            None: "(no uncertainty)",
        }[r.significant]
        ci = f"± {r.ci95:.2g}" if math.isfinite(r.ci95) else "–"
        lines.append(
            f"{r.name:32} {num(r.a, r.a_stderr):>20} {num(r.b, r.b_stderr):>20} "
            f"{num(r.diff) + rel:>22}  {ci:>13}  {verdict}"
        )
    n_sig = sum(r.significant is True for r in rows)
    n_known = sum(r.significant is not None for r in rows)
    lines.append(
        f"{n_sig} of the {n_known} figures with an uncertainty differ beyond it "
        "(95 %); with many figures a few do by chance (1 in 20 each)"
    )
    return "\n".join(lines)
