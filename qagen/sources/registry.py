"""Episode sources by name: ``--source alfred:PATH``, ``--source plain:PATH``, or a bare path.

A new source is one module with a class that follows :class:`~qagen.sources.base.EpisodeSource`
and one entry in :data:`SOURCES`; ingest, replay, build and validate open it through
:func:`open_source` and never name it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from qagen.plumbing.errors import UsageError

from .base import EpisodeSource, SourceNotFound


def _alfred(path: str | None) -> EpisodeSource:
    from .alfred import AlfredSource

    return AlfredSource(path)


def _plain(path: str | None) -> EpisodeSource:
    from .plain import PlainSource

    if path is None:
        raise UsageError("--source plain:PATH needs the path of a .jsonl file or folder of them")
    return PlainSource(path)


# name → opener of the source at a path (None: the source's default location, where it has one)
SOURCES: dict[str, Callable[[str | None], EpisodeSource]] = {"alfred": _alfred, "plain": _plain}


def _guess(path: Path) -> str:
    """The source a bare path holds: plain-format episodes, else ALFRED."""
    from .plain import SUFFIXES

    if path.is_file() and path.name.endswith(SUFFIXES):
        return "plain"
    if path.is_dir() and not any(path.glob("json_2.1.0_*")) and not (path / "data").is_dir() \
            and any(f.name.endswith(SUFFIXES) for f in path.iterdir()):
        return "plain"
    return "alfred"


def open_source(spec: Any = None) -> EpisodeSource:
    """The source ``spec`` names: a source itself; ``"<name>:<path>"`` or ``"<name>"`` (its default
    location) of :data:`SOURCES`; a bare path (plain-format files, else ALFRED); None: ALFRED at its
    default location (``$ALFRED_DATA``, else ``../shared/alfred``)."""
    if spec is None:
        return SOURCES["alfred"](None)
    if isinstance(spec, EpisodeSource):
        return spec
    text = str(spec)
    name, sep, rest = text.partition(":")
    if name in SOURCES:
        return SOURCES[name](rest or None)
    if sep and not Path(text).exists() and len(name) > 1:  # "C:\\..." is a path, "foo:bar" a name
        raise UsageError(f"--source {text}: unknown source {name!r}; expected one of "
                         f"{', '.join(f'{n}:PATH' for n in SOURCES)}, or a path")
    return SOURCES[_guess(Path(text))](text)


def one_source(source: Any, alfred: Any) -> Any:
    """The one source of ``source`` and its older spelling ``alfred`` (a path there is ALFRED's)."""
    if source is not None and alfred is not None:
        raise UsageError("--source and --alfred name the same thing: pass one of them")
    if isinstance(alfred, (str, Path)):
        return f"alfred:{alfred}"
    return alfred if source is None else source


def source_path(spec: Any) -> Path | None:
    """The path a spec names, without opening it (None when it names none): for checks that must
    answer before a source is read."""
    if spec is None or isinstance(spec, bool):
        return None
    if isinstance(spec, EpisodeSource):
        return Path(getattr(spec, "path", "")) if getattr(spec, "path", None) else None
    name, sep, rest = str(spec).partition(":")
    if name in SOURCES:
        return Path(rest) if sep and rest else None
    return Path(str(spec))


def source_of_scenes(spec: Any, scenes: set[str]) -> EpisodeSource | None:
    """The source to read what a replay's files do not hold (layouts, floor grids, recorded
    masks) from: the one ``spec`` names; with none named, ALFRED at its default location when it
    is there and knows a layout of every scene in ``scenes`` (another source's own scenes are not
    ALFRED's); else None, and what needs a source is left out."""
    if spec is not None:
        return open_source(spec)
    try:
        src = open_source(None)
    except SourceNotFound:
        return None
    return src if all(src.scene_layout(s).object_types for s in sorted(scenes)) else None


__all__ = ["SOURCES", "one_source", "open_source", "source_of_scenes", "source_path"]
