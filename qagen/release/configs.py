"""A release folder's config: the nine types' (no ``config`` in the manifest) or ``extended``
(``qagen.corpus.extended``), whose types' records are known only while something reads such a
folder. :func:`with_release_types` wraps each reader that takes a release path first."""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager, nullcontext
from pathlib import Path
from typing import Any, TypeVar

import orjson

T = TypeVar("T")


def config_of(release: str | os.PathLike) -> str | None:
    """The manifest's ``config`` (None: the nine types', or no readable manifest: the reader says why)."""
    try:
        m = orjson.loads((Path(release) / "manifest.json").read_bytes())
    except (OSError, orjson.JSONDecodeError):
        return None
    return m.get("config") if isinstance(m, dict) else None


@contextmanager
def release_types(release: str | os.PathLike) -> Iterator[None]:
    """The records of ``release``'s config known while the block runs."""
    if config_of(release) == "extended":
        from qagen.corpus.extended import known  # only a folder of that config loads the generators

        ctx = known()
    else:
        ctx = nullcontext()
    with ctx:
        yield


def config_folders(release: str | os.PathLike) -> dict[str, Path]:
    """name → folder of every config the release's manifest names (``configs``; {} for none)."""
    from qagen.plumbing.releases import named_configs

    try:
        m = orjson.loads((Path(release) / "manifest.json").read_bytes())
    except (OSError, orjson.JSONDecodeError):
        return {}
    return {n: Path(release) / Path(e["path"]).parent for n, e in sorted(named_configs(m).items())}


@contextmanager
def carried_types(release: str | os.PathLike) -> Iterator[None]:
    """:func:`release_types` of ``release`` and of every config it carries: what a reader of all of
    a release's rows (``qagen show``) knows while it runs."""
    with ExitStack() as stack:
        for folder in [Path(release), *config_folders(release).values()]:
            stack.enter_context(release_types(folder))
        yield


def with_release_types(fn: Callable[..., T]) -> Callable[..., T]:
    @functools.wraps(fn)
    def run(release: Any, *args: Any, **kwargs: Any) -> T:
        with release_types(release):
            return fn(release, *args, **kwargs)

    return run


__all__ = ["carried_types", "config_folders", "config_of", "release_types", "with_release_types"]
