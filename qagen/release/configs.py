"""A release folder's config: the nine types' (no ``config`` in the manifest) or ``extended``
(``qagen.corpus.extended``), whose types' records are known only while something reads such a
folder. :func:`with_release_types` wraps each reader that takes a release path first.

And the configs a release folder declares to ``load_dataset`` (:func:`folder_configs`; the card's
front matter and ``croissant.json`` name the same ones): its question rows, their annotations and
the episodes."""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager, nullcontext
from pathlib import Path
from typing import Any, TypeVar

import orjson

from qagen.plumbing.schema import ANNOTATIONS_DIR, EPISODES_DIR, QA_SPLITS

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


def config_folders(release: str | os.PathLike, manifest: dict[str, Any] | None = None) -> dict[str, Path]:
    """name → folder of every config the release's manifest (``manifest``, else its file) names
    (``configs``; {} for none)."""
    from qagen.plumbing.releases import named_configs

    try:
        m = orjson.loads((Path(release) / "manifest.json").read_bytes()) if manifest is None else manifest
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


# A release folder's own data configs, by the manifest key that lists their shards: the question
# rows (``default``, what ``load_dataset(folder)`` returns), their analysis columns (from generator 7)
# and the episodes' replay states (from generator 5).
DATA_CONFIGS = (("default", "shards"), (ANNOTATIONS_DIR, "annotation_shards"),
                (EPISODES_DIR, "episode_shards"))


def data_files(manifest: dict[str, Any], key: str) -> dict[str, str]:
    """split → the glob of its shards of one manifest list (``shards``, ...), the splits in the
    corpus's order; {} where the manifest has no such shards."""
    dirs = {e["split"]: Path(e["path"]).parent.as_posix() for e in manifest.get(key, [])}
    order = [s for s in QA_SPLITS if s in dirs] + sorted(set(dirs) - set(QA_SPLITS))
    return {s: f"{dirs[s]}/*.parquet" for s in order}


def config_name(kind: str, tag: str = "") -> str:
    """The name of a folder's config of ``kind`` (``DATA_CONFIGS``), ``tag`` the folder's config
    name ("" for the release folder itself): ``extended``, ``extended_annotations``, ..."""
    return (tag if kind == "default" else f"{tag}_{kind}") if tag else kind


def folder_configs(manifest: dict[str, Any], prefix: str = "",
                   tag: str = "") -> list[tuple[str, dict[str, str]]]:
    """(config name, split → data files) of one release folder's configs; ``prefix``: the folder's
    path in the release, ``tag``: its config's name."""
    out = []
    for name, key in DATA_CONFIGS:
        files = data_files(manifest, key)
        if files:
            out.append((config_name(name, tag), {s: prefix + f for s, f in files.items()}))
    return out


__all__ = ["DATA_CONFIGS", "carried_types", "config_folders", "config_name", "config_of", "data_files",
           "folder_configs", "release_types", "with_release_types"]
