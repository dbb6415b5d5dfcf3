"""The ``Episode`` record: one ALFRED trajectory, parsed, checked and trimmed.

Everything downstream (replay, question generation, training) reads episodes through this
dataclass, never the raw JSON. Parsing checks every field a later stage relies on and
raises :class:`EpisodeError` naming the file and the field, so one bad trajectory can be
quarantined with its reason instead of failing the run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

import orjson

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
    episode_id: str  # ALFRED task_id
    split: str
    task_path: str  # "<task>/<trial>" as in oct21.json
    scene: str  # "FloorPlan202"
    scene_num: int
    task_type: str
    pddl_params: dict[str, Any]
    init_action: dict[str, float]  # x, y, z, rotation, horizon
    object_poses: tuple[ObjectPose, ...]
    object_toggles: tuple[dict[str, Any], ...]
    dirty_and_empty: bool
    random_seed: int
    high_pddl: tuple[HighStep, ...]
    low_actions: tuple[LowAction, ...]
    annotations: tuple[Annotation, ...]
    source: str = field(default="", compare=False)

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
        return asdict(self)

    def to_json(self) -> bytes:
        """``to_dict()`` as key-sorted JSON, without building it: ``asdict`` deep-copies every
        nested dict and was most of ingest's time."""
        opts = orjson.OPT_SORT_KEYS | orjson.OPT_PASSTHROUGH_DATACLASS
        return orjson.dumps(self, default=_fields, option=opts)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Episode:
        return cls(
            episode_id=d["episode_id"],
            split=d["split"],
            task_path=d["task_path"],
            scene=d["scene"],
            scene_num=d["scene_num"],
            task_type=d["task_type"],
            pddl_params=d["pddl_params"],
            init_action=d["init_action"],
            object_poses=tuple(ObjectPose(**p) for p in d["object_poses"]),
            object_toggles=tuple(d["object_toggles"]),
            dirty_and_empty=d["dirty_and_empty"],
            random_seed=d["random_seed"],
            high_pddl=tuple(
                HighStep(h["high_idx"], h["action"], tuple(h["args"]), h["planner"]) for h in d["high_pddl"]
            ),
            low_actions=tuple(
                LowAction(
                    a["idx"],
                    a["high_idx"],
                    a["action"],
                    a["object_id"],
                    a["receptacle_object_id"],
                    tuple(a["bbox"]) if a["bbox"] is not None else None,
                    a["api"],
                )
                for a in d["low_actions"]
            ),
            annotations=tuple(Annotation(a["task_desc"], tuple(a["high_descs"])) for a in d["annotations"]),
            source=d.get("source", ""),
        )

    @classmethod
    def from_json(cls, data: bytes | str) -> Episode:
        return cls.from_dict(orjson.loads(data))


def _fields(record: Any) -> dict[str, Any]:
    # orjson writes dataclass fields in declaration order; as a dict they are sorted like to_dict's
    return {name: getattr(record, name) for name in record.__dataclass_fields__}


# -- parsing ------------------------------------------------------------------------


def _get(d: Any, key: str, typ: type | tuple[type, ...], source: str, path: str) -> Any:
    if not isinstance(d, dict):
        raise EpisodeError(source, path.rsplit(".", 1)[0] or path, "expected an object")
    if key not in d:
        raise EpisodeError(source, path, "missing")
    v = d[key]
    if typ is float:
        typ = (int, float)
    if not isinstance(v, typ) or (isinstance(v, bool) and typ in ((int, float), int)):
        tname = typ.__name__ if isinstance(typ, type) else "/".join(t.__name__ for t in typ)
        raise EpisodeError(source, path, f"expected {tname}, got {type(v).__name__}")
    return v


def parse_episode(data: bytes | dict, split: str, task_path: str, source: str) -> Episode:
    """Parse and check one traj_data.json (bytes or already-loaded dict)."""
    if isinstance(data, bytes | bytearray):
        try:
            text = bytes(data).decode("utf-8")
        except UnicodeDecodeError as e:
            raise EpisodeError(source, "<file>", f"not UTF-8 ({e.reason} at byte {e.start})") from None
        try:
            d = orjson.loads(text)
        except orjson.JSONDecodeError as e:
            raise EpisodeError(source, "<file>", f"invalid JSON ({e})") from None
    else:
        d = data
    if not isinstance(d, dict):
        raise EpisodeError(source, "<file>", "top level is not an object")

    task_id = _get(d, "task_id", str, source, "task_id")
    scene = _get(d, "scene", dict, source, "scene")
    if "plan" not in d:
        raise EpisodeError(source, "plan", "missing (test splits have no plan; nothing to replay)")
    task_type = _get(d, "task_type", str, source, "task_type")
    pddl = _get(d, "pddl_params", dict, source, "pddl_params")
    floor_plan = _get(scene, "floor_plan", str, source, "scene.floor_plan")
    scene_num = _get(scene, "scene_num", int, source, "scene.scene_num")
    init = _get(scene, "init_action", dict, source, "scene.init_action")
    init_action = {
        k: float(_get(init, k, float, source, f"scene.init_action.{k}"))
        for k in ("x", "y", "z", "rotation", "horizon")
    }
    poses = []
    for i, p in enumerate(_get(scene, "object_poses", list, source, "scene.object_poses")):
        base = f"scene.object_poses[{i}]"
        name = _get(p, "objectName", str, source, f"{base}.objectName")
        pos = _get(p, "position", dict, source, f"{base}.position")
        rot = p.get("rotation") or {}
        poses.append(
            ObjectPose(
                name,
                *(float(_get(pos, k, float, source, f"{base}.position.{k}")) for k in "xyz"),
                *(float(rot.get(k, 0.0)) for k in "xyz"),
            )
        )
    toggles = (
        _get(scene, "object_toggles", list, source, "scene.object_toggles")
        if "object_toggles" in scene
        else []
    )
    dirty = bool(scene.get("dirty_and_empty", False))
    seed = scene.get("random_seed", 0)
    if not isinstance(seed, int):
        raise EpisodeError(source, "scene.random_seed", f"expected int, got {type(seed).__name__}")

    plan = _get(d, "plan", dict, source, "plan")
    hp = _get(plan, "high_pddl", list, source, "plan.high_pddl")
    if not hp:
        raise EpisodeError(source, "plan.high_pddl", "empty")
    high = []
    for i, h in enumerate(hp):
        base = f"plan.high_pddl[{i}]"
        da = _get(h, "discrete_action", dict, source, f"{base}.discrete_action")
        action = _get(da, "action", str, source, f"{base}.discrete_action.action")
        args = _get(da, "args", list, source, f"{base}.discrete_action.args")
        if not all(isinstance(a, str) for a in args):
            raise EpisodeError(source, f"{base}.discrete_action.args", "expected a list of strings")
        hidx = _get(h, "high_idx", int, source, f"{base}.high_idx")
        if hidx != i:
            raise EpisodeError(source, f"{base}.high_idx", f"is {hidx}, expected {i}")
        planner = h.get("planner_action") or {}
        if not isinstance(planner, dict):
            raise EpisodeError(source, f"{base}.planner_action", "expected an object")
        if action == "GotoLocation":
            loc = planner.get("location")
            if not isinstance(loc, str) or len(loc.split("|")) != 5:
                raise EpisodeError(source, f"{base}.planner_action.location", f"bad location {loc!r}")
        high.append(HighStep(hidx, action, tuple(args), planner))

    la = _get(plan, "low_actions", list, source, "plan.low_actions")
    if not la:
        raise EpisodeError(source, "plan.low_actions", "empty")
    lows = []
    last_h = 0
    for i, a in enumerate(la):
        base = f"plan.low_actions[{i}]"
        api = _get(a, "api_action", dict, source, f"{base}.api_action")
        action = _get(api, "action", str, source, f"{base}.api_action.action")
        if action not in NAV_ACTIONS and action not in INTERACT_ACTIONS:
            raise EpisodeError(source, f"{base}.api_action.action", f"unknown action {action!r}")
        hidx = _get(a, "high_idx", int, source, f"{base}.high_idx")
        if not (0 <= hidx < len(high)) or hidx < last_h:
            raise EpisodeError(source, f"{base}.high_idx", f"{hidx} out of order or outside the plan")
        last_h = hidx
        oid = api.get("objectId")
        rid = api.get("receptacleObjectId")
        if action in INTERACT_ACTIONS and not isinstance(oid, str):
            raise EpisodeError(source, f"{base}.api_action.objectId", "missing for an interaction")
        bbox = None
        dargs = (a.get("discrete_action") or {}).get("args")
        if isinstance(dargs, dict) and isinstance(dargs.get("bbox"), list) and len(dargs["bbox"]) == 4:
            bbox = tuple(int(v) for v in dargs["bbox"])
        keep = {k: api[k] for k in API_KEYS if k in api}
        lows.append(LowAction(i, hidx, action, oid, rid if isinstance(rid, str) else None, bbox, keep))

    anns_raw = _get(
        _get(d, "turk_annotations", dict, source, "turk_annotations"),
        "anns",
        list,
        source,
        "turk_annotations.anns",
    )
    anns = []
    for i, a in enumerate(anns_raw):
        base = f"turk_annotations.anns[{i}]"
        td = _get(a, "task_desc", str, source, f"{base}.task_desc")
        hd = _get(a, "high_descs", list, source, f"{base}.high_descs")
        if not all(isinstance(s, str) for s in hd):
            raise EpisodeError(source, f"{base}.high_descs", "expected a list of strings")
        anns.append(Annotation(td, tuple(hd)))

    return Episode(
        episode_id=task_id,
        split=split,
        task_path=task_path,
        scene=floor_plan,
        scene_num=scene_num,
        task_type=task_type,
        pddl_params=pddl,
        init_action=init_action,
        object_poses=tuple(poses),
        object_toggles=tuple(toggles),
        dirty_and_empty=dirty,
        random_seed=seed,
        high_pddl=tuple(high),
        low_actions=tuple(lows),
        annotations=tuple(anns),
        source=source,
    )
