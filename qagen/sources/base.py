"""What an episode source is: the one protocol ingest, replay, build and validate read episodes through.

A source is a place episodes come from (ALFRED's archives, a plain episode file of one's own:
``qagen.sources.registry`` names them). It lists its splits, yields each split's episodes as
:class:`~qagen.sources.episode.Episode` records (or, for one that fails its checks, an
:class:`Unreadable` with the reason), gives each scene's layout for the replay, and the checksums
of its inputs for the manifests. Room type and task type travel on the episode itself
(``Episode.room``, ``Episode.task_type``), so a build that reads only the replay folder has them
too, and nothing downstream knows which source ran.

Beyond the protocol a source may have what only some recordings hold; the stages after ingest ask
for it through :func:`floor_grid` and :func:`recorded_masks`, which answer "none" for a source
without it, so that they never name a source.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from .episode import Episode


class SourceNotFound(FileNotFoundError):
    """A source's data is not where it was looked for (ALFRED's default location, for one)."""


@dataclass(frozen=True)
class Unreadable:
    """A record of a split that is no usable episode: quarantined by ingest with ``reason``."""

    episode_id: str  # the record's own id where it has one, else where it sits
    split: str
    task_path: str
    source: str  # file (and member or line) it came from
    reason: str  # "<field>: <what is wrong>"


@dataclass(frozen=True)
class Layout:
    """What a source knows of a scene beyond one episode's object poses (ALFRED: ``gen/layouts``):
    the object types present (static ones such as CounterTop included) and, per receptacle that
    opens, the pose ``x, z, rotation, horizon`` an agent interacts with it from."""

    object_types: tuple[str, ...] = ()
    openable: dict[str, list[float]] = field(default_factory=dict)


@runtime_checkable
class EpisodeSource(Protocol):
    """Where episodes come from. ``spec`` (``"<name>:<path>"``) opens the same source again in
    another process (``qagen.sources.registry.open_source``): ingest's workers do."""

    name: str
    spec: str

    def splits(self) -> tuple[str, ...]:
        """The splits whose episodes have a plan, so questions can be made from them."""
        ...

    def episodes(self, split: str, part: int = 0, parts: int = 1) -> Iterator[Episode | Unreadable]:
        """The split's episodes in the source's own order; with ``parts``, only every
        ``parts``-th from the ``part``-th on (ingest sorts what it keeps)."""
        ...

    def scene_layout(self, scene: str) -> Layout:
        """The scene's layout (an empty one where the source knows none: the replay then takes the
        scene's objects from each episode's poses)."""
        ...

    def checksums(self, splits: list[str] | tuple[str, ...] | None = None) -> dict[str, str]:
        """Input name → sha256 (or ``tree:<sha256>``) of what the splits are read from."""
        ...


def floor_grid(src: Any, scene: str) -> Any:
    """The scene's reachable floor positions, an ``(N, 2)`` array of ``x, z``, where the source
    records them (ALFRED: ``gen/layouts/<scene>-layout.npy``); else None."""
    own = getattr(src, "floor_grid", None)
    return own(scene) if own is not None else None


def recorded_masks(src: Any, split: str, task_paths: set[str]) -> dict[str, dict[int, Any]]:
    """task path → {low action index: the target's recorded run-length mask}, for the episodes
    of ``task_paths`` whose source recorded masks ({} for a source that records none)."""
    own = getattr(src, "recorded_masks", None)
    return own(split, task_paths) if own is not None else {}


__all__ = ["EpisodeSource", "Layout", "SourceNotFound", "Unreadable", "floor_grid", "recorded_masks"]
