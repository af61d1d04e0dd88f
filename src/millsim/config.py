"""Numba flags, set in one place.

``cache=True`` keeps compiled kernels on disk so that a second run starts fast.
``fastmath`` stays off: the physics tests compare against analytic values and
runs must be reproducible bit for bit.
"""

from numba import njit as _njit

NUMBA_OPTIONS = {"cache": True, "fastmath": False, "nogil": True}


def jit(func):
    """Compile ``func`` with the project's Numba options."""
    return _njit(**NUMBA_OPTIONS)(func)
