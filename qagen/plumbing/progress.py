"""Progress of long work, one helper for every stage.

On a terminal: a tqdm bar that names what it counts (episodes, questions). Into a file or a
pipe (``make all > log``): one line per stage when it ends, with its count and time, instead
of a bar's carriage-return updates. :func:`set_quiet` (the CLIs' ``--quiet``) silences both.

    with progress.bar(len(items), "replay valid_seen", "episodes") as b:
        for x in items:
            ...
            b.update()

    for row in progress.iterate(rows, "load train", "episodes"):
        ...
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import Any, TextIO, TypeVar

T = TypeVar("T")
_QUIET = False


def set_quiet(quiet: bool = True) -> None:
    """Silence every bar and stage line of this process (``--quiet``)."""
    global _QUIET
    _QUIET = quiet


def is_quiet() -> bool:
    return _QUIET


def bars_on(stream: TextIO | None = None) -> bool:
    """Whether bars are drawn: not quiet, and the stream (stderr) is a terminal."""
    stream = stream if stream is not None else sys.stderr
    return not _QUIET and bool(getattr(stream, "isatty", lambda: False)())


class _Lines:
    """A bar's stand-in off a terminal: counts silently, writes one line when closed."""

    def __init__(self, total: int | None, desc: str, unit: str, stream: TextIO):
        self.total, self.desc, self.unit, self.stream = total, desc, unit, stream
        self.n, self._t0, self._closed = 0, time.perf_counter(), False
        self.postfix: dict[str, Any] = {}

    def update(self, n: int = 1) -> None:
        self.n += n

    def set_postfix(self, **values: Any) -> None:
        """What the line ends with (a running loss), as tqdm's ``set_postfix``."""
        self.postfix = values

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        done = f"{self.n:,}"
        if self.total is not None and self.n != self.total:
            done += f" of {self.total:,}"
        after = "".join(f", {k} {v}" for k, v in self.postfix.items())
        print(f"{self.desc}: {done} {self.unit} in {time.perf_counter() - self._t0:.1f} s{after}",
              file=self.stream, flush=True)

    def __enter__(self) -> _Lines:
        return self

    def __exit__(self, *exc: Any) -> None:
        if exc[0] is not None:  # a failed or abandoned stage: its error is the line that counts
            self._closed = True
        self.close()


class _Off:
    n = 0

    def update(self, n: int = 1) -> None:
        self.n += n

    def set_postfix(self, **values: Any) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> _Off:
        return self

    def __exit__(self, *exc: Any) -> None:
        pass


def bar(total: int | None, desc: str, unit: str, enabled: bool = True, stream: TextIO | None = None):
    """A progress counter with ``update(n=1)``, ``set_postfix(**values)`` and ``close()`` (also a
    context manager).

    ``unit`` says what is counted, plural ("episodes", "questions"); ``enabled=False`` (a
    library caller's ``progress=False``) or :func:`set_quiet` make it silent."""
    stream = stream if stream is not None else sys.stderr
    if not enabled or _QUIET:
        return _Off()
    if bars_on(stream):
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit=f" {unit}", file=stream, dynamic_ncols=True)
    return _Lines(total, desc, unit, stream)


def iterate(items: Iterable[T], desc: str, unit: str, total: int | None = None, enabled: bool = True,
            stream: TextIO | None = None) -> Iterator[T]:
    """``items``, counted by a :func:`bar` as they are taken."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    with bar(total, desc, unit, enabled, stream) as b:
        for x in items:
            yield x
            b.update()


__all__ = ["bar", "bars_on", "is_quiet", "iterate", "set_quiet"]
