"""The ``Episode`` record: one recorded trajectory, parsed, checked and trimmed.

Everything downstream (replay, question generation, training) reads episodes through this
dataclass, never a source's own files: an episode source (``qagen.sources.base``) turns its
records into Episodes, so nothing downstream knows which source ran. Parsing checks every field
a later stage relies on and raises :class:`EpisodeError` naming the file and the field, so one
bad trajectory can be quarantined with its reason instead of failing the run. This module also
parses ALFRED's ``traj_data.json`` (:func:`parse_episode`), whose names the record keeps.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import msgspec

from qagen.plumbing.rooms import room_type as scene_room_type

# Low-action keys that AI2-THOR needs to re-execute a step (ALFRED's replay keeps these).
API_KEYS = ("action", "objectId", "receptacleObjectId", "placeStationary", "forceAction", "moveMagnitude")
NAV_ACTIONS = frozenset({"MoveAhead", "RotateLeft", "RotateRight", "LookUp", "LookDown"})
INTERACT_ACTIONS = frozenset(
    {
        "PickupObject",
        "PutObject",
        "OpenObject",
        "CloseObject",
        "ToggleObjectOn",
        "ToggleObjectOff",
        "SliceObject",
    }
)


class EpisodeError(ValueError):
    """A trajectory that cannot be used, with the file and field at fault."""

    def __init__(self, source: str, field_name: str, message: str):
        self.source = source
        self.field = field_name
        self.message = message
        super().__init__(f"{source}: {field_name}: {message}")

    @property
    def reason(self) -> str:
        return f"{self.field}: {self.message}"


@dataclass(frozen=True, slots=True)
class ObjectPose:
    name: str  # "Mug_291e6e8a"
    x: float
    y: float
    z: float
    rx: float = 0.0
    ry: float = 0.0
    rz: float = 0.0

    @property
    def object_type(self) -> str:
        return self.name.split("_", 1)[0]


@dataclass(frozen=True, slots=True)
class HighStep:
    high_idx: int
    action: str  # discrete action: GotoLocation, PickupObject, ..., NoOp
    args: tuple[str, ...]  # lower-case types, e.g. ("keychain", "sofa")
    planner: dict[str, Any]  # planner_action as recorded (location, objectId, receptacleObjectId, ...)


@dataclass(frozen=True, slots=True)
class LowAction:
    idx: int
    high_idx: int
    action: str  # api action name
    object_id: str | None
    receptacle_object_id: str | None
    bbox: tuple[int, int, int, int] | None  # target's box in the 300x300 frame, interactions only
    api: dict[str, Any]  # the API_KEYS subset of api_action, for re-execution


@dataclass(frozen=True, slots=True)
class Annotation:
    task_desc: str
    high_descs: tuple[str, ...]


@dataclass(frozen=True)
class Episode:
    episode_id: str  # ALFRED task_id, or the source's own id
    split: str
    task_path: str  # "<task>/<trial>" as in oct21.json (a source without tasks: the episode id)
    scene: str  # "FloorPlan202"
    scene_num: int  # the AI2-THOR scene to reset to (FloorPlanN's N), for the simulator backend
    task_type: str
    pddl_params: dict[str, Any]  # the task's parameters as the source records them ({}: none)
    init_action: dict[str, float]  # x, y, z, rotation, horizon
    object_poses: tuple[ObjectPose, ...]
    object_toggles: tuple[dict[str, Any], ...]  # AI2-THOR scene reset settings, for the simulator
    dirty_and_empty: bool
    random_seed: int
    high_pddl: tuple[HighStep, ...]  # the plan steps (a trailing NoOp ends it)
    low_actions: tuple[LowAction, ...]
    annotations: tuple[Annotation, ...]
    source: str = field(default="", compare=False)
    # The room type (``qagen.plumbing.rooms.ROOM_NAMES``) where the source names it; UNSET (and
    # left out of the JSON, so ALFRED's episodes keep their bytes) when the scene's AI2-THOR
    # number tells it. Read it as ``room``.
    room_type: int | msgspec.UnsetType = msgspec.UNSET

    @property
    def room(self) -> int:
        """The episode's room type: the source's, else the one its FloorPlanN scene tells."""
        return scene_room_type(self.scene) if self.room_type is msgspec.UNSET else self.room_type

    @property
    def steps(self) -> tuple[HighStep, ...]:
        """Plan steps that are actions (NoOp/End removed)."""
        return tuple(h for h in self.high_pddl if h.action != "NoOp")

    def qa_view(self) -> Episode:
        """The episode as question generation reads it: no object poses or toggles, and only
        the low actions that are not navigation (what was seen comes from the replay tables)."""
        return replace(self, object_poses=(), object_toggles=(),
                       low_actions=tuple(a for a in self.low_actions if a.action not in NAV_ACTIONS))

    # -- serialisation -------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self).items() if v is not msgspec.UNSET}

    def to_json(self) -> bytes:
        """``to_dict()`` as key-sorted JSON, written by msgspec straight from the records."""
        return _EPISODE_ENCODER.encode(self)

    @classmethod
    def from_json(cls, data: bytes | str) -> Episode:
        """The episode ``to_json`` wrote (msgspec builds the records straight from the JSON)."""
        return _EPISODE_DECODER.decode(data)


_EPISODE_DECODER = msgspec.json.Decoder(Episode)
_EPISODE_ENCODER = msgspec.json.Encoder(order="sorted")


# -- parsing ------------------------------------------------------------------------
# The part of traj_data.json an Episode is made from, as msgspec types: decoding checks every
# type and skips the rest (the images list, the masks: most of the bytes) without building
# Python objects for it. A field the checks below need but the types cannot express (a known
# action, an id an interaction needs, indices in order) is checked after decoding.


class _Xyz(msgspec.Struct):
    x: float
    y: float
    z: float


class _Rotation(msgspec.Struct):
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


class _Pose(msgspec.Struct):
    objectName: str  # noqa: N815 (ALFRED's names)
    position: _Xyz
    rotation: _Rotation | None = None


class _Init(msgspec.Struct):
    x: float
    y: float
    z: float
    rotation: float
    horizon: float


class _Scene(msgspec.Struct):
    floor_plan: str
    scene_num: int
    init_action: _Init
    object_poses: list[_Pose]
    object_toggles: list[dict[str, Any]] = []
    dirty_and_empty: Any = False
    random_seed: int = 0


class _Discrete(msgspec.Struct):
    action: str
    args: list[str]


class _High(msgspec.Struct):
    discrete_action: _Discrete
    high_idx: int
    planner_action: dict[str, Any] | None = None


class _LowArgs(msgspec.Struct):
    bbox: list[float] | None = None  # kept when it has 4 numbers; "mask", beside it, is skipped


class _LowDiscrete(msgspec.Struct):
    args: _LowArgs | list[Any] | None = None


# api_action: its action, and each other key of API_KEYS as recorded (UNSET where absent)
_Api = msgspec.defstruct("_Api", [("action", str)] + [(k, Any, msgspec.UNSET) for k in API_KEYS[1:]])


class _Low(msgspec.Struct):
    api_action: _Api
    high_idx: int
    discrete_action: _LowDiscrete | None = None


class _Plan(msgspec.Struct):
    high_pddl: list[_High]
    low_actions: list[_Low]


class _Ann(msgspec.Struct):
    task_desc: str
    high_descs: list[str]


class _Anns(msgspec.Struct):
    anns: list[_Ann]


class _Traj(msgspec.Struct):
    task_id: str
    scene: _Scene
    plan: _Plan | None = None  # absent on the test splits (and so are the fields below)
    task_type: str | msgspec.UnsetType = msgspec.UNSET
    pddl_params: dict[str, Any] | msgspec.UnsetType = msgspec.UNSET
    turk_annotations: _Anns | msgspec.UnsetType = msgspec.UNSET


_DECODER = msgspec.json.Decoder(_Traj)
_AT = re.compile(r"^(.*?)(?: - at `\$(.*)`)?$", re.S)
_MISSING = re.compile(r"^Object missing required field `(.+)`$")
_UNKNOWN = re.compile(r"^Object contains unknown field `(.+)`$")


def _checked(data: bytes | dict, source: str) -> _Traj:
    return decode_checked(data, _DECODER, _Traj, source)


def decode_checked(data: bytes | dict, decoder: msgspec.json.Decoder, typ: type, source: str) -> Any:
    """Decode (bytes, with ``decoder``) or convert (a loaded dict, to ``typ``) and type-check; an
    EpisodeError names ``source`` and the field (``<file>`` for the record as a whole)."""
    try:
        if isinstance(data, bytes | bytearray):
            try:  # the decoder checks UTF-8 only in what it keeps: a file must be UTF-8 throughout
                bytes(data).decode("utf-8")
            except UnicodeDecodeError as e:
                raise EpisodeError(source, "<file>", f"not UTF-8 ({e.reason} at byte {e.start})") from None
            return decoder.decode(data)
        return msgspec.convert(data, typ)
    except msgspec.ValidationError as e:
        message, path = _AT.match(str(e)).groups()
        path = (path or "").lstrip(".")
        missing, unknown = _MISSING.match(message), _UNKNOWN.match(message)
        if missing:
            path, message = f"{path}.{missing.group(1)}".lstrip("."), "missing"
        elif unknown:  # a record type that forbids unknown fields (the plain format's)
            path, message = f"{path}.{unknown.group(1)}".lstrip("."), "unknown field (misspelt?)"
        else:
            message = message[0].lower() + message[1:].replace("`", "")
        raise EpisodeError(source, path or "<file>", message) from None
    except msgspec.DecodeError as e:
        raise EpisodeError(source, "<file>", f"invalid JSON ({e})") from None


class _Image(msgspec.Struct):
    low_idx: int
    image_name: str


class _TrajImages(_Traj):
    images: list[_Image] = []  # ALFRED's frames (qagen.sources.frames), beside what the episode reads


_IMAGES_DECODER = msgspec.json.Decoder(_TrajImages)


def parse_episode_and_images(data: bytes, split: str, task_path: str,
                             source: str) -> tuple[Episode, list[tuple[int, str]] | None]:
    """:func:`parse_episode` of a traj_data.json and its ``images`` as (low_idx, image_name), in
    one decode of the file; None for images that do not decode (the episode is parsed alone then,
    its own errors as they are)."""
    try:
        bytes(data).decode("utf-8")
        d = _IMAGES_DECODER.decode(data)
    except (UnicodeDecodeError, msgspec.DecodeError, msgspec.ValidationError):
        return parse_episode(data, split, task_path, source), None
    return _episode_of(d, split, task_path, source), [(i.low_idx, i.image_name) for i in d.images]


def parse_episode(data: bytes | dict, split: str, task_path: str, source: str) -> Episode:
    """Parse and check one traj_data.json (bytes or already-loaded dict)."""
    return _episode_of(_checked(data, source), split, task_path, source)


def _episode_of(d: _Traj, split: str, task_path: str, source: str) -> Episode:
    if d.plan is None:
        raise EpisodeError(source, "plan", "missing (test splits have no plan; nothing to replay)")
    for name in ("task_type", "pddl_params", "turk_annotations"):
        if getattr(d, name) is msgspec.UNSET:
            raise EpisodeError(source, name, "missing")
    scene, plan = d.scene, d.plan
    ia = scene.init_action
    poses = []
    for p in scene.object_poses:
        r = p.rotation if p.rotation is not None else _Rotation()
        poses.append(ObjectPose(p.objectName, p.position.x, p.position.y, p.position.z, r.x, r.y, r.z))
    if not plan.high_pddl:
        raise EpisodeError(source, "plan.high_pddl", "empty")
    high = []
    for i, h in enumerate(plan.high_pddl):
        base = f"plan.high_pddl[{i}]"
        if h.high_idx != i:
            raise EpisodeError(source, f"{base}.high_idx", f"is {h.high_idx}, expected {i}")
        planner = h.planner_action or {}
        if h.discrete_action.action == "GotoLocation":
            loc = planner.get("location")
            if not isinstance(loc, str) or len(loc.split("|")) != 5:
                raise EpisodeError(source, f"{base}.planner_action.location", f"bad location {loc!r}")
        high.append(HighStep(i, h.discrete_action.action, tuple(h.discrete_action.args), planner))

    if not plan.low_actions:
        raise EpisodeError(source, "plan.low_actions", "empty")
    lows = []
    last_h = 0
    for i, a in enumerate(plan.low_actions):
        base = f"plan.low_actions[{i}]"
        api = a.api_action
        action = api.action
        if action not in NAV_ACTIONS and action not in INTERACT_ACTIONS:
            raise EpisodeError(source, f"{base}.api_action.action", f"unknown action {action!r}")
        hidx = a.high_idx
        if not (0 <= hidx < len(high)) or hidx < last_h:
            raise EpisodeError(source, f"{base}.high_idx", f"{hidx} out of order or outside the plan")
        last_h = hidx
        oid = api.objectId if isinstance(api.objectId, str) else None
        rid = api.receptacleObjectId if isinstance(api.receptacleObjectId, str) else None
        if action in INTERACT_ACTIONS and oid is None:
            raise EpisodeError(source, f"{base}.api_action.objectId", "missing for an interaction")
        bbox = None
        args = a.discrete_action.args if a.discrete_action is not None else None
        if isinstance(args, _LowArgs) and args.bbox is not None and len(args.bbox) == 4:
            bbox = tuple(int(v) for v in args.bbox)
        keep = {k: v for k in API_KEYS if (v := getattr(api, k)) is not msgspec.UNSET}
        lows.append(LowAction(i, hidx, action, oid, rid, bbox, keep))

    return Episode(
        episode_id=d.task_id,
        split=split,
        task_path=task_path,
        scene=scene.floor_plan,
        scene_num=scene.scene_num,
        task_type=d.task_type,
        pddl_params=d.pddl_params,
        init_action={"x": ia.x, "y": ia.y, "z": ia.z, "rotation": ia.rotation, "horizon": ia.horizon},
        object_poses=tuple(poses),
        object_toggles=tuple(scene.object_toggles),
        dirty_and_empty=bool(scene.dirty_and_empty),
        random_seed=scene.random_seed,
        high_pddl=tuple(high),
        low_actions=tuple(lows),
        annotations=tuple(Annotation(a.task_desc, tuple(a.high_descs)) for a in d.turk_annotations.anns),
        source=source,
    )
