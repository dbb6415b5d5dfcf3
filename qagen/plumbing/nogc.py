"""The cyclic garbage collector off for a stage that loads a split into Python objects.

A stage holds millions of small long-lived objects (replay states, per-instance first sights, rows)
and makes few reference cycles, so the collector finds nothing and rescans them over and over:
measured, the nine types' build took 1.9x as long with it on (and in a forked worker its scans copy
every inherited page), and loading the train split's per-instance detail 3.6x (13.7 s against 3.8 s).
Switched on while they are alive its first pass alone takes seconds, so it comes back on only once
the stage's frame, and what it loaded (freed by reference counting), is gone.
"""

from __future__ import annotations

import functools
import gc
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


def without_cyclic_gc(fn: Callable[..., T]) -> Callable[..., T]:
    """``fn`` run with the cyclic collector off, and on again (if it was) once it returns."""

    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> T:
        was = gc.isenabled()
        gc.disable()
        try:
            return fn(*args, **kwargs)
        finally:
            if was:
                gc.enable()

    return run


__all__ = ["without_cyclic_gc"]
