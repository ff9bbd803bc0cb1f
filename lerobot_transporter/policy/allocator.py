"""Keep freed CPU memory for reuse: glibc ``malloc`` tuned so that tensors do not cost page faults.

With glibc's defaults, a freed block above the (dynamic) mmap threshold goes back to the kernel
with ``munmap`` and the top of the heap is trimmed past ``M_TRIM_THRESHOLD``, so every training
step maps its activations anew and the kernel zeroes each page on first touch. At 1/4 width a
60-step Transporter training took 3.6-4.9 million minor page faults and 7-11% of its CPU time in
the kernel; with the settings below, 0.6-1.7 million and 1-5%, and it ran 4-17% faster in four
paired runs on an AMD EPYC core (``benchmarks/allocator_ab.sh``, results in
``benchmarks/results/allocator_ab_amd_epyc_avx2.md``). Peak RSS grew 1-6%.

The settings, as ``mallopt(3)`` applies them (the same as the ``MALLOC_*_`` environment
variables, which must be set before the process starts; this works after):

- ``M_MMAP_THRESHOLD`` 32 MiB (glibc's maximum on 64-bit): blocks up to it come from the heap;
- ``M_TRIM_THRESHOLD`` 2 GiB (the largest C ``int``): the heap's free top is kept, not returned;
- ``M_TOP_PAD`` 256 MiB: the heap grows in large steps.

Setting any of them turns glibc's dynamic threshold off. Process-wide, like
``torch.set_flush_denormal``; a no-op (returning False) where the C library is not glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform

# mallopt parameter numbers (glibc <malloc.h>)
M_TRIM_THRESHOLD = -1
M_TOP_PAD = -2
M_MMAP_THRESHOLD = -3

#: (parameter, value) pairs applied by ``keep_freed_memory``.
SETTINGS = ((M_MMAP_THRESHOLD, 32 * 2**20), (M_TRIM_THRESHOLD, 2**31 - 1), (M_TOP_PAD, 256 * 2**20))

_applied = False


def _libc():
    """glibc as a ctypes library, or None on any other C library / platform."""
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return None
    name = ctypes.util.find_library("c") or "libc.so.6"
    try:
        return ctypes.CDLL(name)
    except OSError:
        return None


def keep_freed_memory(libc=None) -> bool:
    """Apply ``SETTINGS`` with ``mallopt`` once per process; True if glibc accepted all of them.

    ``libc``: the library to call (tests pass a stand-in); default glibc, found at run time.
    """
    global _applied
    if _applied:
        return True
    libc = _libc() if libc is None else libc
    if libc is None or not hasattr(libc, "mallopt"):
        return False
    ok = True
    for param, value in SETTINGS:
        # mallopt returns 1 on success, 0 on a rejected value; its int argument is C int
        ok &= bool(libc.mallopt(ctypes.c_int(param), ctypes.c_int(value)))
    _applied = ok
    return ok


__all__ = ["SETTINGS", "keep_freed_memory"]
