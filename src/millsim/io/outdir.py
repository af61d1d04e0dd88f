"""Output folders: checked before a run starts, made when it does."""

from __future__ import annotations

import json
import os
import shutil
import socket
import sys
from datetime import UTC, datetime
from pathlib import Path

try:
    import fcntl
except ImportError:  # (Windows: runs are not locked)
    fcntl = None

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
        raise ScenarioError(
            key,
            value,
            f"{what} would write about {need / 2**30:.3g} GiB, "
            f"more than the {free / 2**30:.3g} GiB free under "
            f"{parent}",
        )


LOCK_NAME = ".millsim.lock"


class RunLock:
    """An exclusive lock on a run folder for a run's whole life: ``flock`` on
    ``DIR/.millsim.lock``, which holds the holder's process id, host, start time and
    command.  The kernel drops the lock when its process ends, however it ends, so a
    folder left by a dead run is free again; the file itself stays (removing it would
    let two runs lock two different files).  Where ``fcntl`` is missing (Windows) or
    the file system has no locks (some network mounts), runs are not locked."""

    def __init__(self, out: Path, key: str):
        self.out, self.key = Path(out), key
        self._fh = None

    def acquire(self) -> None:
        """Take the lock (the folder must exist), or refuse naming the holder."""
        if self._fh is not None or fcntl is None:
            return
        fh = open(self.out / LOCK_NAME, "a+")  # noqa: SIM115 (held open for the run's life)
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            raise _in_use(self.out, self.key) from None
        except OSError:  # a file system without locks (some network mounts): run unlocked
            fh.close()
            return
        fh.seek(0)
        fh.truncate()
        fh.write(
            json.dumps(
                {
                    "pid": os.getpid(),
                    "host": socket.gethostname(),
                    "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
                    "command": " ".join(sys.argv)[:300],
                }
            )
        )
        fh.flush()
        self._fh = fh

    def release(self) -> None:
        if self._fh is not None:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _in_use(out: Path, key: str) -> ScenarioError:
    try:
        held = json.loads((out / LOCK_NAME).read_text())
        who = (
            f"process {held['pid']} on {held['host']}, since {held['started_utc']}: "
            f"{held['command']}"
        )
    except (OSError, ValueError, KeyError, TypeError):
        who = "another process"
    return ScenarioError(
        key,
        str(out),
        f"is in use by another run ({who}); wait for it to end or give another folder",
    )


def check_unlocked(out: Path, key: str) -> None:
    """Refuse a folder that a live run holds (``RunLock``); takes and gives back the lock
    at once, writing nothing.  A check only: the run itself takes the lock for good."""
    path = Path(out) / LOCK_NAME
    if fcntl is None or not path.is_file():
        return
    try:
        fh = open(path)  # noqa: SIM115
    except OSError:
        return
    with fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise _in_use(Path(out), key) from None
        except OSError:  # (no locks on this file system)
            return
        fcntl.flock(fh, fcntl.LOCK_UN)
