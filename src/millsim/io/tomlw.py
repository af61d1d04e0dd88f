"""A small TOML writer for resolved scenarios (tomllib only reads)."""

from __future__ import annotations

import json
import math
from typing import Any


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _is_table_list(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _table(prefix: str, data: dict[str, Any], header: str | None, lines: list[str]) -> None:
    if header is not None:
        lines.append(f"\n{header}")
    for key, val in data.items():
        if not isinstance(val, dict) and not _is_table_list(val):
            lines.append(f"{key} = {_value(val)}")
    for key, val in data.items():
        name = f"{prefix}{key}"
        if isinstance(val, dict):
            _table(name + ".", val, f"[{name}]", lines)
        elif _is_table_list(val):
            for item in val:
                _table(name + ".", item, f"[[{name}]]", lines)


def dumps(data: dict[str, Any]) -> str:
    """TOML text of a dict whose values are scalars, lists, tables or lists of tables."""
    lines: list[str] = []
    _table("", data, None, lines)
    return "\n".join(lines).lstrip("\n") + "\n"
