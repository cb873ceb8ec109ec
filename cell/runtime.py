"""Process-wide settings that the `cell` command (and the benchmarks, which time what it does) applies once at
start-up. The libraries under it (perception/, models/, skills/) keep no global state and set none of this.

`keep_arrays_on_heap`: glibc's malloc serves every block over its mmap threshold (128 KB at start) from fresh
pages of the OS, and hands the top of its heap back to the OS once more than its trim threshold (twice the mmap
threshold) is free there. Each image-sized array (a 640×480 mask is 0.3 MB as bytes, 1.2 MB as floats; the
segmentation network's feature maps are up to 4 MB) then costs a page fault for every 4 KB it touches, on every
image: per dev photo ≈ 1,000 faults in the instance stage, 1,500 in the classical segmenter and 3,900 in the
learned one, against 0–10 with the thresholds set. glibc raises the mmap threshold on its own after such a block
is freed, but it keeps handing the heap's top back, and the next image faults it in again. With both
thresholds set the blocks stay on the heap and are reused: the learned segmenter ran 36 → 26 ms on the dev
photos (1 torch thread) and the instance stage on annotated masks 11 → 9 ms (docs/perception.md, Speed). The
price is memory: up to `trim_mb` of freed heap stays with the process.
"""

from __future__ import annotations

import ctypes
import os
import sys

_M_TRIM_THRESHOLD = -1  # glibc's mallopt parameters (malloc.h)
_M_MMAP_THRESHOLD = -3


def keep_arrays_on_heap(mmap_mb: int = 32, trim_mb: int = 128) -> bool:
    """Blocks up to `mmap_mb` MB come from the heap, which keeps up to `trim_mb` MB free before it shrinks
    (glibc's M_MMAP_THRESHOLD and M_TRIM_THRESHOLD; 32 MB is the most its own adjustment would reach). Returns
    whether the settings were applied: not off glibc (macOS, musl), and not where the user set either one
    through the environment (MALLOC_MMAP_THRESHOLD_, MALLOC_TRIM_THRESHOLD_), which wins."""
    if not sys.platform.startswith("linux") or {"MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_"} & set(os.environ):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the process's own symbols, libc's among them (no library search)
    except (OSError, AttributeError):  # not glibc
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, mmap_mb << 20)) and bool(mallopt(_M_TRIM_THRESHOLD, trim_mb << 20))
