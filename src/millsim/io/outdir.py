"""Output folders: checked before a run starts, made when it does."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from millsim.errors import ScenarioError


def check_out_dir(out: Path, key: str) -> None:
    """Refuse an output folder that cannot be one: a file, a path under a file, or a
    folder (or nearest existing parent) that cannot be written.  Creates nothing."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ScenarioError(key, str(out), "is a file, not a folder; give a folder for the results")
    parent = out
    while not parent.exists():
        if parent.parent == parent:
            break
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise ScenarioError(key, str(out), f"{parent} is a file, so no folder can be made under it")
    if parent.exists() and not os.access(parent, os.W_OK | os.X_OK):
        raise ScenarioError(key, str(out), f"{parent} is not writable")


def make_out_dir(out: Path, key: str) -> None:
    """Make the folder (and its parents); an OS refusal becomes one clear line."""
    try:
        Path(out).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError(key, str(out), f"cannot make this folder ({exc.strerror})") from None


def check_free_space(out: Path, need: float, key: str, value: object, what: str) -> None:
    """Refuse a run whose output (``need`` bytes, estimated) would not fit on the disk."""
    parent = Path(out)
    while not parent.exists() and parent.parent != parent:
        parent = parent.parent
    try:
        free = shutil.disk_usage(parent).free
    except OSError:
        return
    if need > 0.9 * free:
        raise ScenarioError(key, value, f"{what} would write about {need / 2**30:.3g} GiB, "
                                        f"more than the {free / 2**30:.3g} GiB free under "
                                        f"{parent}")  # fmt: skip
