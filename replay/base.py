"""What every replay backend produces, and the contract it implements.

A backend turns one :class:`~qagen.sources.episode.Episode` (plus its scene layout) into an
:class:`EpisodeReplay`: one :class:`StateRow` per state — state k is the state low action k
is executed from, state L (L = number of low actions) the final state — and the scene's
object inventory. ``replay.tables`` writes these as the ``states`` and ``scenes`` Parquet
tables; every backend writes the same tables, tagged with its name.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

# object_type is re-exported: replay's modules take it from here, beside the types below
from qagen.plumbing.text import object_type as object_type

if TYPE_CHECKING:
    from qagen.sources.episode import Episode


class ReplayError(RuntimeError):
    """An episode this backend cannot follow; it is quarantined with this reason."""


class BackendUnavailable(RuntimeError):
    """The backend cannot start here (no simulator, no display, no cache...)."""


@dataclass(frozen=True)
class SceneLayout:
    """ALFRED's ``gen/layouts`` for one scene."""

    scene: str
    object_types: tuple[str, ...]  # FloorPlanN-objects.json
    # objectId → x, z, rotation, horizon of the pose ALFRED interacts with it from
    openable: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)


class StateRow(NamedTuple):
    """One state of an episode (a named tuple: a replay makes ~50 an episode, and
    ``replay.tables.states_columns`` transposes them into columns at once)."""

    state_idx: int
    high_idx: int  # of low action k; for the final state, the last one's
    action: str  # api action of low action k; "End" for the final state
    x: float
    y: float
    z: float
    rotation: float  # degrees, 0 = +z, 90 = +x
    horizon: float  # degrees, positive looks down
    visible_object_ids: tuple[str, ...]  # sorted AI2-THOR objectIds
    visible_types: tuple[str, ...]  # sorted unique objectTypes
    # Pixel (u, v) in the 300x300 frame of the centre of low action k's target (the receptacle for
    # PutObject) as the backend places it; None for navigation, the final state, or when unknown.
    target_xy: tuple[float, float] | None = None
    # The frame-clipped pixel box [u1, v1, u2, v2] of that target as the backend places it.
    target_bbox: tuple[float, float, float, float] | None = None
    # Objects within the visibility rule widened by a safety margin (a superset of
    # visible_object_ids; the geometry backend's NEAR_* margins), sorted.
    near_object_ids: tuple[str, ...] = ()


@dataclass(frozen=True)
class EpisodeReplay:
    episode_id: str
    split: str
    scene: str
    object_types: tuple[str, ...]  # every type present at the start of the episode, sorted
    backend: str
    states: Sequence[StateRow]  # a tuple, or rows made from ``columns`` when first read
    object_ids: tuple[str, ...] = ()  # every object instance placed at the start (known position)
    unplaced_types: tuple[str, ...] = ()  # object_types of which some instance may lack a position
    model_version: str = ""  # the backend's model version (geometry: REPLAY_MODEL_VERSION)
    columns: Any = None  # the states as ``replay.tables.StateColumns``, where the backend makes them so

    def __post_init__(self) -> None:
        # a backend that lists no instances vouches for no type: every type may hold an unplaced one
        if not self.object_ids:
            object.__setattr__(self, "unplaced_types", tuple(self.object_types))


class Backend(Protocol):
    name: str

    def replay(self, episode: Episode, layout: SceneLayout) -> EpisodeReplay:
        """Replay one episode; raise ReplayError for an episode that cannot be followed."""
        ...


