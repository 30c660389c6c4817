"""Keep glibc's allocator from returning the training step's big buffers to the OS every step.

A training step on the CPU allocates activation and gradient buffers of a few MiB each and frees
them at the end of the step. With glibc's defaults, buffers that size are mapped and unmapped
each time (and the top of the heap is trimmed), so every step pays for fresh zeroed pages. Raising
the mmap threshold to its maximum and the trim threshold above the working set keeps them in the
heap. Nothing computed changes, only where the memory comes from:
``python benchmarks/bench_malloc.py`` measures both settings side by side, and checks that the
losses are the same bits.

Every command applies it when it starts (:func:`bc_lightning.cli_errors.run_cli`). A library
user who imports ``train()`` keeps their own process's settings.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import sys

log = logging.getLogger(__name__)

#: mallopt parameters, from glibc's malloc.h.
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
#: glibc's largest accepted mmap threshold on 64-bit (HEAP_MAX_SIZE / 2); a larger value is refused.
MMAP_THRESHOLD = 32 * 1024 * 1024
#: Freed memory kept in the heap before it is returned: above a training step's working set.
TRIM_THRESHOLD = 256 * 1024 * 1024
#: ``BC_LIGHTNING_MALLOC=system`` leaves glibc's defaults alone.
OPT_OUT_VAR = "BC_LIGHTNING_MALLOC"


def tune_malloc() -> bool:
    """Apply the thresholds above to this process. Returns whether they are in force.

    Nothing is done when ``BC_LIGHTNING_MALLOC=system``, when ``GLIBC_TUNABLES`` already sets a
    ``glibc.malloc`` tunable (the user's choice wins), or when the C library is not glibc.
    """
    if os.environ.get(OPT_OUT_VAR, "").lower() == "system":
        return False
    if "glibc.malloc." in os.environ.get("GLIBC_TUNABLES", ""):
        return False
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl and others: no mallopt, nothing to tune
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1 and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    log.debug("malloc thresholds %s", "set" if ok else "refused by the C library")
    return ok
