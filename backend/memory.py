"""The web process's memory allocator: large buffers go back to the system once freed.

An upload holds a few arrays and buffers of tens of MB for a moment. With glibc's
defaults they come from per-thread arenas (each request runs in a thread of the
pool) and from a heap whose mmap threshold rises after each large free, so the
process keeps the freed memory and its resident size grows from one upload to the
next (docs/benchmarks.md, "Upload and limits"). ``tune_allocator`` fixes the
threshold, bounds the arenas and lets the heap keep up to ``TRIM_THRESHOLD`` of freed
memory between allocations; ``release_free_memory`` hands freed pages back after an
upload. Both do nothing where the C library is not glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from functools import cache

#: glibc's mallopt parameters
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_M_ARENA_MAX = -8
#: allocations from this size on are their own mappings, returned to the system when freed
MMAP_THRESHOLD = 1 << 20
ARENA_MAX = 2
#: freed memory a heap keeps at its top instead of returning it at once. With the mmap
#: threshold fixed, glibc leaves this at 128 KiB: the heap gave its top back after nearly
#: every free of an upload's sub-MiB temporaries, and the next allocation faulted the
#: pages in again (the outcome metrics of a 1,000,000-row file took 0.35 s instead of
#: 0.18 s in process). ``release_free_memory`` returns it once the upload is done.
TRIM_THRESHOLD = 32 << 20


@cache
def _libc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        libc.mallopt  # noqa: B018 - glibc has it, musl and others may not
        libc.malloc_trim  # noqa: B018
    except (OSError, AttributeError, TypeError):
        return None
    return libc


def tune_allocator() -> bool:
    """Fix the mmap and trim thresholds and bound the arenas; whether the C library took it."""
    libc = _libc()
    if libc is None:
        return False
    return all(
        bool(libc.mallopt(param, value))
        for param, value in (
            (_M_MMAP_THRESHOLD, MMAP_THRESHOLD),
            (_M_TRIM_THRESHOLD, TRIM_THRESHOLD),
            (_M_ARENA_MAX, ARENA_MAX),
        )
    )


def release_free_memory() -> None:
    """Give the pages of freed memory back to the system (``malloc_trim``)."""
    libc = _libc()
    if libc is not None:
        libc.malloc_trim(0)
