"""Bounds on expensive work per caller: at most ``HEAVY_PER_PRINCIPAL`` heavy computations
(a surface fitted and proposals optimised, a report drawn) run at once for one principal
in this process; one more is refused with :class:`~backend.errors.Busy` (429 with
``Retry-After``) instead of queueing behind the others and taking both cores.

Counted per process: with several web processes each keeps its own count, which still
bounds one caller to ``HEAVY_PER_PRINCIPAL`` per process.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

from backend.errors import Busy

HEAVY_PER_PRINCIPAL = 2
RETRY_AFTER_S = 5

_lock = threading.Lock()
_running: dict[tuple[str, str], int] = {}


@contextmanager
def heavy(principal: str | None, kind: str) -> Iterator[None]:
    """Count one ``kind`` computation for ``principal`` while the block runs (None: not
    counted, e.g. the CLI or the validation harness)."""
    if principal is None:
        yield
        return
    key = (principal, kind)
    with _lock:
        n = _running.get(key, 0)
        if n >= HEAVY_PER_PRINCIPAL:
            raise Busy(
                f"{n} {kind} requests of yours are already being computed (at most "
                f"{HEAVY_PER_PRINCIPAL} at once): try again in a few seconds",
                retry_after=RETRY_AFTER_S,
            )
        _running[key] = n + 1
    try:
        yield
    finally:
        with _lock:
            left = _running[key] - 1
            if left:
                _running[key] = left
            else:
                del _running[key]


def running(principal: str, kind: str) -> int:
    """How many ``kind`` computations ``principal`` has running now."""
    with _lock:
        return _running.get((principal, kind), 0)
