"""JSON files a strict parser reads: no NaN or Infinity, written atomically."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

UNDEFINED = "undefined"  # the key of {name: why} for values that are null


def strict(data: dict[str, Any], reasons: dict[str, str] | None = None) -> dict[str, Any]:
    """``data`` with every non-finite float at the top level replaced by None, and
    ``data["undefined"][key]`` saying why (from ``reasons``, or a generic reason); a
    value that is None already gets its reason if ``reasons`` has one."""
    out: dict[str, Any] = {}
    why: dict[str, str] = dict(data.get(UNDEFINED) or {})
    for key, val in data.items():
        if key == UNDEFINED:
            continue
        if isinstance(val, float) and not math.isfinite(val):
            out[key] = None
            why.setdefault(key, (reasons or {}).get(key, "not defined for this run"))
        elif val is None and key in (reasons or {}):
            out[key] = None
            why.setdefault(key, reasons[key])
        else:
            out[key] = val
    if why:
        out[UNDEFINED] = why
    return out


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as strict JSON (NaN refused) to a temporary file, then move it to
    ``path``: a reader never sees half a file."""
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_json(path: Path) -> Any:
    """Parse a JSON file strictly (NaN, Infinity refused); ValueError if it is not JSON."""

    def refuse(name: str) -> float:
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(path.read_text(), parse_constant=refuse)
