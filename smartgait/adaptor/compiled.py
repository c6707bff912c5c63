"""The decorator of the adaptor's compiled loops (numba), and where their machine code is
kept.

numba compiles a function the first time it is called with new argument types (seconds
for the rollout). With ``cache=True`` the machine code is kept on disk: in the
``__pycache__`` beside the source where that can be written, else numba's user-wide
cache directory, or ``NUMBA_CACHE_DIR`` if set; a later process loads it in a fraction
of a second. Where none of these can be written (a read-only install under a read-only
home), numba refuses ``cache=True`` at import: then each process compiles for itself
(set ``NUMBA_CACHE_DIR`` to a writable directory to keep the code). Either way the
adaptor compiles when it is made (``rollout_kernel.warm_up``, ``SwingCostTable``), never
in a control tick.
"""

from __future__ import annotations

import numba


def compiled(function):
    """``numba.njit`` with the machine code cached where it can be (see the module), and
    the interpreter lock released while it runs (the robot link's threads go on)."""
    try:
        return numba.njit(cache=True, nogil=True)(function)
    except RuntimeError as error:
        if "no locator available" not in str(error):
            raise
        return numba.njit(cache=False, nogil=True)(function)
