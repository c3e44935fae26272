"""``keep_freed_cpu_memory``: stop glibc from handing large freed CPU blocks back to the kernel.

torch's CPU tensors come from ``malloc``. glibc serves blocks above its mmap threshold (128 KiB, adapting up to
32 MiB) with fresh ``mmap`` pages and returns them on ``free``, and trims the heap top above 128 KiB, so every
large activation of a batched forward/backward is page-faulted and zeroed again by the kernel. Measured on this
project's 2-core VM (1 thread, base config, B=32, 80-150 tokens, 10-40 nodes): a batched forward took ~35k-240k
minor page faults per call, and the batched forward+backward ran 11-15 s after the benchmark's per-sample calls
had fragmented the heap, against 6.4 s with the freed memory kept (the per-sample loop, made of small blocks, is
unaffected). The price: the process keeps its peak heap (RSS does not shrink after a large batch).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

__all__ = ["keep_freed_cpu_memory"]

log = logging.getLogger(__name__)

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc <malloc.h>


def keep_freed_cpu_memory(mmap_threshold: int = 1 << 30, trim_threshold: int = 2**31 - 1) -> bool:
    """Serve blocks up to ``mmap_threshold`` bytes from the heap and keep up to ``trim_threshold`` free bytes at
    its top (glibc ``mallopt``; same as ``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_`` in the
    environment). Call once at process start (training stages, benchmarks) on CPU. Returns False (and logs) where
    glibc is not the allocator or refuses a value; then nothing changes.
    """
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        log.info("keep_freed_cpu_memory: no glibc mallopt (%s); allocator unchanged", name)
        return False
    ok = bool(mallopt(_M_MMAP_THRESHOLD, mmap_threshold)) and bool(mallopt(_M_TRIM_THRESHOLD, trim_threshold))
    if not ok:
        log.warning("keep_freed_cpu_memory: mallopt refused mmap_threshold=%d / trim_threshold=%d",
                    mmap_threshold, trim_threshold)
    return ok
