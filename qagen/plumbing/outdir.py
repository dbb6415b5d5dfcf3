"""An output folder that no reader ever sees half-written, and one writer at a time.

``staged_output(out)`` yields a hidden folder beside ``out`` (same filesystem) to write
into; when the block ends without error the finished folder takes ``out``'s place in one
rename (``renameat2(RENAME_EXCHANGE)`` when ``out`` already holds a release), else it is
removed. Meanwhile a lock beside ``out`` makes a second writer of the same ``out`` refuse.

``out`` must be absent or empty unless ``force``: a folder that holds anything else, a
release included, is never replaced by accident.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from .errors import DataError, UsageError

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2  # <linux/fs.h>


class OutputBusy(DataError):
    """Another process is writing the same output folder."""


def stage_path(out: Path) -> Path:
    return out.parent / f".{out.name}.partial"


def lock_path(out: Path) -> Path:
    return out.parent / f".{out.name}.lock"


def check_output(out: str | os.PathLike, force: bool = False, flag: str = "--out") -> Path:
    """``out`` as a Path, if a build may write it: absent, an empty folder, or (``force``) a
    folder to replace. Raises UsageError/DataError naming the flag otherwise."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{flag} {out}: is a file, not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        what = "a release" if (out / "manifest.json").exists() else "files"
        raise DataError(f"{flag} {out}: the folder holds {what}; a build writes only a new or empty "
                        "folder: pick another, or pass --force to replace it (the new one is written "
                        "beside it and swapped in when finished)")
    base = out.parent
    while not base.exists():  # the folders to make, once the build starts
        base = base.parent
    if not base.is_dir() or not os.access(base, os.W_OK):
        raise DataError(f"{flag} {out}: cannot write in {base} (not a writable folder)")
    return out


_HELD: set[int] = set()  # the lock files' descriptors this process holds


def _drop_inherited_locks() -> None:
    """In a forked child (a build's worker): close the parent's lock descriptors. A flock lives as
    long as any process has its descriptor open, so a worker still exiting after its parent was
    killed kept the output locked, and the next build was refused as busy."""
    for fd in _HELD:
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


os.register_at_fork(after_in_child=_drop_inherited_locks)


@contextlib.contextmanager
def _lock(out: Path) -> Iterator[None]:
    path = lock_path(out)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise OutputBusy(f"{out}: another build (pid {holder}) is writing it; wait for it to end "
                             "or pick another --out") from None
        try:  # the lock file may have been removed by its last holder between our open and flock
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    _HELD.add(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        _HELD.discard(fd)
        os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically; False where the kernel or filesystem cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    if ctypes.get_errno() in (errno.EINVAL, errno.ENOSYS, errno.EPERM):
        return False
    raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()), str(b))


def _swap_in(stage: Path, out: Path) -> None:
    if not out.exists() or (out.is_dir() and not any(out.iterdir())):
        os.replace(stage, out)  # a directory may replace an empty one
        return
    if _exchange(stage, out):
        shutil.rmtree(stage)  # now the old folder
        return
    old = out.parent / f".{out.name}.old"
    shutil.rmtree(old, ignore_errors=True)
    os.replace(out, old)  # fallback: a moment with no folder at all, never a mixed one
    os.replace(stage, out)
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def staged_output(out: str | os.PathLike, force: bool = False) -> Iterator[Path]:
    """Yield the folder to write ``out``'s new content into; see the module docstring."""
    out = check_output(out, force)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _lock(out):
        check_output(out, force)  # again, now that no other build can change it
        stage = stage_path(out)
        shutil.rmtree(stage, ignore_errors=True)  # what a killed build left: ours to clear
        stage.mkdir()
        try:
            yield stage
            _swap_in(stage, out)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise


__all__ = ["OutputBusy", "check_output", "lock_path", "stage_path", "staged_output"]
