"""Numba flags, set in one place.

``cache=True`` keeps compiled kernels on disk so that a second run starts fast.
``fastmath`` allows only ``contract`` (a*b + c as one fused multiply-add, rounded
once: as accurate or more, and faster in the force loop); no reassociation, no
finite-math or approximate-function flags, so a run is reproducible bit for bit on
the same machine and NaN checks keep working.  ``error_model="numpy"``: a float division by
zero gives inf/nan (caught by the integrators' finiteness checks) instead of a
per-division test that raises ZeroDivisionError, a branch in the force loop's
innermost arithmetic.
Parallel kernels use the OpenMP threading layer where it is available (its parallel
regions cost a few µs on these 2-core machines against 50–100 µs for TBB's, which a
step with several parallel loops pays each time), else Numba's own workqueue.
"""

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numba
from numba import njit as _njit

NUMBA_OPTIONS = {
    "cache": True,
    "fastmath": {"contract"},
    "nogil": True,
    "error_model": "numpy",
}

_PACKAGE = Path(__file__).resolve().parent


def kernel_sources_stamp() -> str:
    """A digest of every source file of the package that compiles kernels (holds
    ``@jit``): the stamp of each kernel's disk cache (``_PackageStampLocator``)."""
    digest = hashlib.sha1()
    for path in sorted(_PACKAGE.rglob("*.py")):
        text = path.read_bytes()
        if b"@jit" in text:
            digest.update(str(path.relative_to(_PACKAGE)).encode() + b"\0" + text)
    return digest.hexdigest()


def _install_cache_locator() -> None:
    """Numba stamps a cached kernel with its own source file only, so a kernel that
    inlines a function of another module kept the old version after that module
    changed (a changed ``engine/store.py`` left ``integrators.advance`` running the old
    ``book_ended``).  The kernels of this package are stamped instead with
    ``kernel_sources_stamp``: any change to a kernel module recompiles them all.  On a
    Numba whose caching internals differ, its own locators stay."""
    try:
        from numba.core.caching import CacheImpl, InTreeCacheLocator
    except ImportError:
        return
    stamp: list[str] = []

    class _PackageStampLocator(InTreeCacheLocator):
        def get_source_stamp(self) -> str:
            if not stamp:
                stamp.append(kernel_sources_stamp())
            return stamp[0]

        @classmethod
        def from_function(cls, py_func, py_file):
            if not str(Path(py_file).resolve()).startswith(str(_PACKAGE)):
                return None
            return super().from_function(py_func, py_file)

    if not any(c.__name__ == "_PackageStampLocator" for c in CacheImpl._locator_classes):
        CacheImpl._locator_classes.insert(0, _PackageStampLocator)


_install_cache_locator()

if "NUMBA_THREADING_LAYER" not in os.environ:
    try:
        from numba.np.ufunc import omppool  # noqa: F401

        numba.config.THREADING_LAYER = "omp"
    except ImportError:
        numba.config.THREADING_LAYER = "workqueue"

# Below this many particles one thread is faster than two: a parallel region's fixed
# cost is then more than the work it splits (the measurements: docs/benchmarks_history.md,
# "figures of the code's comments").
PARALLEL_MIN_PARTICLES = 1000


def jit(func):
    """Compile ``func`` with the project's Numba options."""
    return _njit(**NUMBA_OPTIONS)(func)


def jit_parallel(func):
    """Compile ``func`` with the project's options and ``parallel=True`` (prange)."""
    return _njit(parallel=True, **NUMBA_OPTIONS)(func)


def jit_kernel(func):
    """``jit`` without Numba's reference counting (``_nrt=False``): for the per-step
    kernels, which allocate nothing.  With it every array argument is incremented on
    entry and decremented on exit (two atomic calls each); with ~50 arrays per kernel
    that was 16 % of a lab-mill step (perf, 150 balls).  Such a function cannot
    create arrays; it may take views and call any other compiled function."""
    return _njit(_nrt=False, **NUMBA_OPTIONS)(func)


def jit_update(func):
    """``jit_kernel`` without ``contract``: for the update loops, which LLVM vectorises
    or may (newmark's tolerance check too, since it has no library call left).
    With it, whether a multiply and an add were fused came out differently in code
    compiled in one process and loaded from the cache in another (velocity Verlet
    1 ulp apart after one step, so a run resumed in a new process drifted from the
    one never stopped); with plain IEEE operations the vector and scalar forms of a
    loop round alike."""
    return _njit(_nrt=False, **{**NUMBA_OPTIONS, "fastmath": False})(func)


def jit_inline(func):
    """``jit`` with Numba-level inlining into every caller (``inline="always"``): for the
    model dispatchers, which LLVM would otherwise leave as a call per contact."""
    return _njit(inline="always", **NUMBA_OPTIONS)(func)


def compile_lock_path() -> Path:
    """The lock file of ``compile_lock``: one per installed copy of the package."""
    tag = hashlib.sha1(str(Path(__file__).resolve().parent).encode()).hexdigest()[:12]
    return Path(tempfile.gettempdir()) / f"millsim-compile-{tag}.lock"


@contextlib.contextmanager
def compile_lock() -> Iterator[None]:
    """Hold a lock shared by every process of this copy of the package while the body
    runs (``Simulation`` loads its kernels in one).  Numba's disk cache is not safe
    when two processes compile the same functions at once (numba/numba#4807, #10128:
    a cache written so segfaults when loaded, from then on) — the first ``millsim
    sweep`` on a fresh install starts several workers together.  With the lock the
    second process waits for the first and loads what it compiled.  Where no lock can
    be taken (no ``fcntl``, no writable temporary folder) the body runs unlocked.
    Re-entrant within a process (a nested one holds nothing more)."""
    if _LOCK_DEPTH[0] > 0:
        _LOCK_DEPTH[0] += 1
        try:
            yield
        finally:
            _LOCK_DEPTH[0] -= 1
        return
    try:
        import fcntl

        fh = open(compile_lock_path(), "a")  # noqa: SIM115 (held across the yield)
    except (ImportError, OSError):
        yield
        return
    try:
        fcntl.flock(fh, fcntl.LOCK_EX)
        _LOCK_DEPTH[0] = 1
        yield
    finally:
        _LOCK_DEPTH[0] = 0
        fcntl.flock(fh, fcntl.LOCK_UN)
        fh.close()


_LOCK_DEPTH = [0]  # (``compile_lock``'s nesting in this process)
