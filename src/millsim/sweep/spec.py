"""Sweep files: a base scenario and the keys to vary, expanded into validated cases.

    base = "lab_mill.toml"        # relative to the sweep file, or a [base] table inline
    seeds = [1, 2]                # optional: every case once per simulation.seed
    [set]                         # optional: keys set on every case
    "simulation.duration" = 1.0
    [grid]                        # the full grid over these (in this order)
    "mill.speed_fraction" = [0.5, 0.75, 1.0]
    "charge.0.fill_fraction" = [0.2, 0.3]
    [[cases]]                     # and/or listed cases, after the grid's
    "mill.speed_fraction" = 0.6

A key is a scenario key by its dotted path (``charge.0.fill_fraction``: the first
``[[charge]]``). Every case is validated (``Scenario.from_dict``) before any runs; a
bad one is refused with one line naming the case and the key.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from millsim.errors import ScenarioError
from millsim.scenario import Scenario, read_toml

_TOP = ("base", "seeds", "set", "grid", "cases")


@dataclass
class Case:
    """One run of a sweep: the values of the varied keys and the seed."""

    index: int  # position in the sweep (grid first, then listed cases; seeds innermost)
    params: dict[str, Any]  # dotted key → value
    seed: int
    scenario: dict = field(repr=False, default_factory=dict)  # the case's scenario (TOML layout)

    @property
    def id(self) -> str:
        """A name from the case's whole scenario (its parameters, its seed and the base
        they apply to), not its position: a sweep to which cases are added finds the
        results it has, and one whose base scenario was edited runs its cases anew."""
        text = json.dumps(self.scenario, sort_keys=True, default=str)
        return "case-" + hashlib.sha256(text.encode()).hexdigest()[:12]


@dataclass
class Sweep:
    base: dict
    keys: list[str]  # the varied keys, in the order of the table's columns
    cases: list[Case]
    path: Path | None = None


def set_key(d: dict, dotted: str, value: Any, where: str) -> None:
    """Set ``d[dotted]`` in place: tables are made as needed, list items must exist."""
    parts = dotted.split(".")
    node: Any = d
    for k, part in enumerate(parts):
        last = k == len(parts) - 1
        here = ".".join(parts[: k + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(
                    f"{where}.{dotted}",
                    value,
                    f"{'.'.join(parts[:k]) or 'the list'} has {len(node)} "
                    f"entries; '{part}' is not one of 0 to {len(node) - 1}",
                )
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            elif part not in node and parts[k + 1].isdigit():
                raise ScenarioError(
                    f"{where}.{dotted}", value, f"the base has no [[{here}]] entries to index"
                )
            else:
                node = node.setdefault(part, {})
        else:
            raise ScenarioError(f"{where}.{dotted}", value, f"{here} is not a table or a list")


def _table(data: dict, key: str, path: str) -> dict:
    d = data.get(key, {})
    if not isinstance(d, dict):
        raise ScenarioError(f"{path}: {key}", d, f"must be a table [{key}]")
    return d


def load_sweep(path: str | Path) -> Sweep:
    """Read a sweep file and expand and validate its cases."""
    path = Path(path)
    return expand(read_toml(path, "sweep"), path.parent, path)


def expand(data: dict, root: Path, path: Path | None = None) -> Sweep:
    """The cases of a sweep given as a dict (the file's layout); ``root`` resolves ``base``."""
    for key in data:
        if key not in _TOP:
            raise ScenarioError(key, data[key], "unknown key; allowed: " + ", ".join(_TOP))
    base = data.get("base")
    if isinstance(base, str):
        base_path = root / base
        try:
            with base_path.open("rb") as fh:
                base = tomllib.load(fh)
        except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ScenarioError(
                "base", data["base"], f"cannot read {base_path} as a scenario ({exc})"
            ) from None
    if not isinstance(base, dict):
        raise ScenarioError(
            "base",
            base,
            "give a scenario file (a path relative to the sweep file) or a [base] table",
        )
    seeds = data.get("seeds")
    if seeds is not None and (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
        or len(set(seeds)) != len(seeds)
    ):
        raise ScenarioError("seeds", seeds, "must be a list of distinct integers ≥ 0")
    common = _table(data, "set", "sweep")
    grid = _table(data, "grid", "sweep")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ScenarioError(f"grid.{key}", values, "must be a non-empty list of values")
    listed = data.get("cases", [])
    if not isinstance(listed, list) or not all(isinstance(c, dict) and c for c in listed):
        raise ScenarioError(
            "cases", listed, "must be an array of tables [[cases]], each setting at least one key"
        )
    for key, values in grid.items():
        for a, b in itertools.combinations(values, 2):
            if _canonical(a) == _canonical(b):
                raise ScenarioError(
                    f"grid.{key}", values, f"gives {a!r} and {b!r}, one value twice; give each once"
                )
    keys = list(grid)
    for c in listed:
        keys += [k for k in c if k not in keys]
    if seeds is not None:
        for where, table in (
            ("set", common),
            ("grid", grid),
            *((f"cases[{k}]", c) for k, c in enumerate(listed)),
        ):
            if "simulation.seed" in table:
                raise ScenarioError(
                    f"{where}.simulation.seed",
                    table["simulation.seed"],
                    "is set by the sweep's seeds (every case runs once per "
                    "seed); give the seeds there, or drop seeds",
                )
    points = (
        [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())]
        if grid
        else []
    )
    points += [dict(c) for c in listed]
    if not points:
        points = [{}]  # a sweep of the base alone (over seeds)
    start = copy.deepcopy(base)
    for key, value in common.items():
        set_key(start, key, value, "set")
    cases: list[Case] = []
    for params in points:
        for seed in seeds or [None]:
            scn = copy.deepcopy(start)
            for key, value in params.items():
                set_key(scn, key, value, f"case {len(cases)}")
            if seed is not None:
                scn.setdefault("simulation", {})["seed"] = seed
            case = Case(
                len(cases),
                params,
                int(scn.get("simulation", {}).get("seed", 0))
                if isinstance(scn.get("simulation", {}), dict)
                else 0,
                scn,
            )
            try:
                Scenario.from_dict(scn)
            except ScenarioError as err:
                raise ScenarioError(
                    f"case {case.index} ({_show(params)}) {err.key}", err.value, err.allowed
                ) from None
            cases.append(case)
    seen: dict[str, Case] = {}
    for c in cases:  # (1 and 1.0 are one value: canonical JSON, integral floats as ints)
        text = json.dumps(_canonical(c.scenario), sort_keys=True, default=str)
        if text in seen:
            raise ScenarioError(
                f"case {c.index}",
                _show(c.params),
                f"is the same scenario as case {seen[text].index} "
                f"({_show(seen[text].params)}): same parameters and seed",
            )
        seen[text] = c
    return Sweep(base, keys, cases, path)


def _canonical(value: Any) -> Any:
    """``value`` with integral floats as ints, through lists and tables: what makes two
    cases one scenario (``1`` and ``1.0`` are one speed)."""
    if isinstance(value, dict):
        return {k: _canonical(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_canonical(v) for v in value]
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _show(params: dict) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in params.items()) or "base"
