"""The ``plain`` episode source: episodes of one's own, one JSON object a line.

A group with its own AI2-THOR logs writes each episode as one line of a ``.jsonl`` file (or
``.jsonl.gz``; a folder of them is read in name order) and builds a corpus with
``--source plain:PATH``. The format is ``schemas/episode.schema.json`` (README, "Episodes of your
own"); ``qagen export-episodes`` writes ALFRED in it. A line names its split, scene, room type and
task type; the scene's object poses and the agent's start pose; the plan's steps; the low actions
with their targets; and the human annotations (a task description and one text per step).

Every line is checked like an ALFRED trajectory (``qagen.sources.episode``): a line that breaks a
rule is quarantined with the field at fault (``<file>:<line>``), a line whose split cannot be read
stops the run (it belongs to no split).
"""

from __future__ import annotations

import gzip
import hashlib
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec

from qagen.plumbing.errors import DataError
from qagen.plumbing.rooms import scene_num as floorplan_num

from .base import Layout, Unreadable
from .episode import (
    INTERACT_ACTIONS,
    NAV_ACTIONS,
    Annotation,
    Episode,
    EpisodeError,
    HighStep,
    LowAction,
    ObjectPose,
    decode_checked,
)

SUFFIXES = (".jsonl", ".jsonl.gz")
# An episode id ends up in every question id ("<episode_id>/<qtype>/<k>"), a split in file names.
_ID = re.compile(r"[A-Za-z0-9_.-]+")
_SPLIT = re.compile(r"[a-z0-9_]+")
RESERVED_SPLITS = ("ood",)  # the corpus's fixed out-of-distribution questions


class _Struct(msgspec.Struct, forbid_unknown_fields=True):
    """A record of the format: a misspelt field is an error, not silently skipped."""


class _Pose(_Struct):
    name: str  # AI2-THOR objectName, "Mug_291e6e8a": its type is the part before "_"
    x: float
    y: float
    z: float
    rx: float = 0.0
    ry: float = 0.0
    rz: float = 0.0


class _Init(_Struct):
    x: float
    y: float
    z: float
    rotation: float
    horizon: float


class _Step(_Struct):
    action: str  # GotoLocation, PickupObject, ..., NoOp (ends the plan)
    args: list[str] = []
    planner: dict[str, Any] = {}


class _Low(_Struct):
    step: int
    action: str
    object_id: str | None = None
    receptacle_object_id: str | None = None
    bbox: list[float] | None = None
    mask: Any = None  # accepted, not kept: the corpus reads boxes only
    api: dict[str, Any] | None = None


class _Ann(_Struct):
    task_desc: str
    step_descs: list[str]


class _Simulator(_Struct):
    scene_num: int | None = None
    object_toggles: list[dict[str, Any]] = []
    dirty_and_empty: bool = False
    random_seed: int = 0


class _Line(_Struct):
    episode_id: str
    split: str
    scene: str
    task_type: str
    init_pose: _Init
    object_poses: list[_Pose]
    steps: list[_Step]
    low_actions: list[_Low]
    annotations: list[_Ann]
    room_type: int | None = None
    task_path: str | None = None
    source: str | None = None
    task_params: dict[str, Any] = {}
    scene_objects: list[str] = []
    openable_poses: dict[str, list[float]] = {}
    simulator: _Simulator | None = None
    frames: list[str | None] | None = None  # the image of each state (ALFRED's names), if any


class _FramesOf(msgspec.Struct):
    episode_id: Any = None
    frames: list[str | None] | None = None


_FRAMES = msgspec.json.Decoder(_FramesOf)


class _MasksOf(msgspec.Struct):
    episode_id: Any = None
    task_path: Any = None
    low_actions: list[dict[str, Any]] = []


_MASKS = msgspec.json.Decoder(_MasksOf)


class _Head(msgspec.Struct):
    """What a line is filed under, read without the rest."""

    split: str
    episode_id: Any = None
    task_path: Any = None


class _SceneOf(msgspec.Struct):
    scene: str = ""
    scene_objects: list[str] = []
    openable_poses: dict[str, list[float]] = {}


_DECODER = msgspec.json.Decoder(_Line)
_HEAD = msgspec.json.Decoder(_Head)
_SCENE = msgspec.json.Decoder(_SceneOf)


def parse_plain(data: bytes | dict, source: str) -> Episode:
    """One line of the plain format as an Episode; an EpisodeError names ``source`` and the field."""
    d: _Line = decode_checked(data, _DECODER, _Line, source)

    def bad(field_name: str, message: str) -> EpisodeError:
        return EpisodeError(source, field_name, message)

    if not _ID.fullmatch(d.episode_id):
        raise bad("episode_id", f"{d.episode_id!r}: use letters, digits and _ . - only")
    if not _SPLIT.fullmatch(d.split) or d.split in RESERVED_SPLITS:
        raise bad("split", f"{d.split!r}: use lower-case letters, digits and _ ({', '.join(RESERVED_SPLITS)} "
                           "is the corpus's own)")
    for name in ("scene", "task_type"):
        if not _ID.fullmatch(getattr(d, name)):
            raise bad(name, f"{getattr(d, name)!r}: use letters, digits and _ . - only")
    try:
        num: int | None = floorplan_num(d.scene)
    except ValueError:
        num = None
    room: int | msgspec.UnsetType = msgspec.UNSET
    if d.room_type is not None:
        if d.room_type < 0:
            raise bad("room_type", f"{d.room_type}: expected a non-negative integer")
        if num is None or d.room_type != num // 100:  # else AI2-THOR's numbering says it already
            room = d.room_type
    elif num is None:
        raise bad("room_type", f"missing (scene {d.scene!r} is no FloorPlanN, whose number would tell it)")
    for oid, pose in d.openable_poses.items():
        if len(pose) != 4:
            raise bad(f"openable_poses.{oid}", f"{len(pose)} numbers, expected x, z, rotation, horizon")

    if not d.steps:
        raise bad("steps", "empty")
    high = tuple(HighStep(i, s.action, tuple(s.args), s.planner) for i, s in enumerate(d.steps))
    if not d.low_actions:
        raise bad("low_actions", "empty")
    lows = []
    last = 0
    for i, a in enumerate(d.low_actions):
        base = f"low_actions[{i}]"
        if a.action not in NAV_ACTIONS and a.action not in INTERACT_ACTIONS:
            known = ", ".join(sorted(NAV_ACTIONS | INTERACT_ACTIONS))
            raise bad(f"{base}.action", f"unknown action {a.action!r} (expected one of {known})")
        if not (0 <= a.step < len(high)) or a.step < last:
            raise bad(f"{base}.step", f"{a.step} out of order or outside the {len(high)} steps")
        last = a.step
        if a.action in INTERACT_ACTIONS and not a.object_id:
            raise bad(f"{base}.object_id", "missing for an interaction")
        if a.bbox is not None and len(a.bbox) != 4:
            raise bad(f"{base}.bbox", f"{len(a.bbox)} numbers, expected x1, y1, x2, y2")
        api = a.api
        if api is None:  # what the simulator is sent to re-execute it: the action on its targets
            targets = (("objectId", a.object_id), ("receptacleObjectId", a.receptacle_object_id))
            api = {"action": a.action} | {k: v for k, v in targets if v}
        bbox = tuple(int(v) for v in a.bbox) if a.bbox is not None else None
        lows.append(LowAction(i, a.step, a.action, a.object_id, a.receptacle_object_id, bbox, api))

    sim = d.simulator or _Simulator()
    ia = d.init_pose
    return Episode(
        episode_id=d.episode_id,
        split=d.split,
        task_path=d.task_path or d.episode_id,
        scene=d.scene,
        scene_num=sim.scene_num if sim.scene_num is not None else (num or 0),
        task_type=d.task_type,
        pddl_params=d.task_params,
        init_action={"x": ia.x, "y": ia.y, "z": ia.z, "rotation": ia.rotation, "horizon": ia.horizon},
        object_poses=tuple(ObjectPose(p.name, p.x, p.y, p.z, p.rx, p.ry, p.rz) for p in d.object_poses),
        object_toggles=tuple(sim.object_toggles),
        dirty_and_empty=sim.dirty_and_empty,
        random_seed=sim.random_seed,
        high_pddl=high,
        low_actions=tuple(lows),
        annotations=tuple(Annotation(a.task_desc, tuple(a.step_descs)) for a in d.annotations),
        source=d.source or source,
        room_type=room,
    )


def plain_record(ep: Episode, layout: Layout | None = None,
                 frames: tuple[str | None, ...] | None = None) -> dict[str, Any]:
    """The plain-format line of an episode (the inverse of :func:`parse_plain`: parsing it gives
    the same Episode back, byte for byte as ``Episode.to_json``); ``frames``: the image of each
    state, where the source has them (ALFRED's)."""
    line: dict[str, Any] = {
        "episode_id": ep.episode_id,
        "split": ep.split,
        "task_path": ep.task_path,
        "scene": ep.scene,
    }
    if ep.room_type is not msgspec.UNSET:
        line["room_type"] = ep.room_type
    line |= {
        "task_type": ep.task_type,
        "task_params": ep.pddl_params,
        "source": ep.source,
        "init_pose": ep.init_action,
        "object_poses": [{"name": p.name, "x": p.x, "y": p.y, "z": p.z, "rx": p.rx, "ry": p.ry, "rz": p.rz}
                         for p in ep.object_poses],
    }
    if layout is not None:
        line["scene_objects"] = list(layout.object_types)
        line["openable_poses"] = {k: list(v) for k, v in sorted(layout.openable.items())}
    line["simulator"] = {"scene_num": ep.scene_num, "object_toggles": list(ep.object_toggles),
                         "dirty_and_empty": ep.dirty_and_empty, "random_seed": ep.random_seed}
    line["steps"] = [{"action": h.action, "args": list(h.args), "planner": h.planner} for h in ep.high_pddl]
    line["low_actions"] = [
        {"step": a.high_idx, "action": a.action, "object_id": a.object_id,
         "receptacle_object_id": a.receptacle_object_id, "bbox": list(a.bbox) if a.bbox else None,
         "api": a.api}
        for a in ep.low_actions
    ]
    line["annotations"] = [{"task_desc": a.task_desc, "step_descs": list(a.high_descs)}
                           for a in ep.annotations]
    if frames is not None:
        line["frames"] = list(frames)
    return line


class PlainSource:
    """A ``.jsonl``/``.jsonl.gz`` file of plain-format episodes, or a folder of them."""

    name = "plain"

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if self.path.is_dir():
            self.files = tuple(sorted(f for f in self.path.iterdir() if f.name.endswith(SUFFIXES)))
            if not self.files:
                raise DataError(f"{self.path}: no {' or '.join(SUFFIXES)} episode files in this folder")
        elif self.path.is_file():
            self.files = (self.path,)
        else:
            raise DataError(f"plain episode source {self.path}: no such file or folder")
        self.spec = f"{self.name}:{self.path}"
        self._splits: tuple[str, ...] | None = None
        self._layouts: dict[str, tuple[Layout, str]] | None = None

    def _lines(self) -> Iterator[tuple[str, bytes]]:
        """(``<file>:<line>``, bytes) of every line that is not blank, in file and line order."""
        for f in self.files:
            opener = gzip.open if f.name.endswith(".gz") else open
            with opener(f, "rb") as fh:
                for n, line in enumerate(fh, 1):
                    if line.strip():
                        yield f"{f}:{n}", line

    def _head(self, where: str, line: bytes) -> _Head:
        # A line that cannot be filed under a split belongs to none: it stops the run (a line
        # that can is quarantined by episodes() with its field instead).
        try:
            return _HEAD.decode(line)
        except msgspec.ValidationError as e:  # JSON, but no object with a string split
            raise DataError(f"{where}: split: {e}; every line is one JSON object with its split "
                            "(schemas/episode.schema.json)") from None
        except msgspec.DecodeError as e:
            raise DataError(f"{where}: not JSON ({e}); every line is one JSON object "
                            "(schemas/episode.schema.json)") from None

    def splits(self) -> tuple[str, ...]:
        """The splits the lines name, in the order they first occur."""
        if self._splits is None:
            self._splits = tuple(dict.fromkeys(self._head(w, line).split for w, line in self._lines()))
        return self._splits

    def episodes(self, split: str, part: int = 0, parts: int = 1) -> Iterator[Episode | Unreadable]:
        if not 0 <= part < parts:
            raise ValueError(f"part {part} of {parts}: expected 0 <= part < parts")
        i = -1
        for where, line in self._lines():
            head = self._head(where, line)
            if head.split != split:
                continue
            i += 1
            if i % parts != part:
                continue
            try:
                yield parse_plain(line, where)
            except EpisodeError as e:
                eid = head.episode_id if isinstance(head.episode_id, str) and head.episode_id else where
                path = head.task_path if isinstance(head.task_path, str) and head.task_path else eid
                yield Unreadable(eid, split, path, where, e.reason)

    def state_frames(self, split: str) -> dict[str, tuple[str | None, ...]] | None:
        """episode_id → the image of each state, for the split's lines that name frames (None:
        no line does; the episodes config then names no frame)."""
        out: dict[str, tuple[str | None, ...]] = {}
        for where, line in self._lines():
            if self._head(where, line).split != split:
                continue
            try:
                d = _FRAMES.decode(line)
            except (msgspec.DecodeError, msgspec.ValidationError):
                continue  # episodes() quarantines the line with its reason
            if isinstance(d.episode_id, str) and d.frames is not None:
                out[d.episode_id] = tuple(d.frames)
        return out or None

    def recorded_masks(self, split: str, task_paths: set[str]) -> dict[str, dict[int, Any]]:
        """task path → {low action index: its ``mask``}, for the split's lines that give masks."""
        out: dict[str, dict[int, Any]] = {}
        for where, line in self._lines():
            if self._head(where, line).split != split:
                continue
            try:
                d = _MASKS.decode(line)
            except (msgspec.DecodeError, msgspec.ValidationError):
                continue  # episodes() quarantines the line with its reason
            path = d.task_path if isinstance(d.task_path, str) and d.task_path else d.episode_id
            if path in task_paths:
                out[path] = {k: a["mask"] for k, a in enumerate(d.low_actions) if a.get("mask")}
        return out

    def scene_layout(self, scene: str) -> Layout:
        """The layout the scene's lines give: the same on each line that gives one (else a DataError
        naming two that differ), an empty one where none does."""
        if self._layouts is None:
            self._layouts = {}
            for where, line in self._lines():
                try:
                    d = _SCENE.decode(line)
                except (msgspec.ValidationError, msgspec.DecodeError):
                    continue  # the episode is quarantined when read; its layout counts for nothing
                if not (d.scene_objects or d.openable_poses):
                    continue  # a line may leave the layout to another line of its scene
                lay = Layout(tuple(d.scene_objects), dict(sorted(d.openable_poses.items())))
                first = self._layouts.setdefault(d.scene, (lay, where))
                if first[0] != lay:
                    raise DataError(f"{where}: scene_objects/openable_poses of scene {d.scene} differ "
                                    f"from those of {first[1]} (a scene has one layout)")
        return self._layouts.get(scene, (Layout(), ""))[0]

    def checksums(self, splits: list[str] | tuple[str, ...] | None = None) -> dict[str, str]:
        """sha256 of each episode file (any may hold any split, so every file counts)."""
        out = {}
        for f in self.files:
            h = hashlib.sha256()
            with open(f, "rb") as fh:
                for block in iter(lambda fh=fh: fh.read(1 << 20), b""):
                    h.update(block)
            out[f.name] = h.hexdigest()
        return out


__all__ = ["PlainSource", "parse_plain", "plain_record"]
