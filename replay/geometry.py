"""The headless geometry backend: ALFRED's discrete actions replayed without a simulator.

Poses follow exactly from ``init_action`` and the discrete actions (MoveAhead 0.25 m along the
heading, Rotate ±90°, Look ±15°). Objects are oriented boxes (``replay.objects``: calibrated
sizes) that follow the episode (``replay.scene``: pickups, puts, open/close, slices).

A state's visible objects are the boxes that reach into the camera's frustum with their nearest
point within 1.5 m of the eye, minus every object inferred inside a closed container
(``replay.camera``, ``replay.scene``): what counts as seen is surely seen. Its near objects pass
the same rule widened by ``NEAR_RANGE_MARGIN`` and ``NEAR_ANGLE_MARGIN_DEG``, minus only what a
closed *trusted* container holds (``replay.containment``): what never counts as near is surely
unseen, whatever an untrusted container was guessed to hide.
"""

from __future__ import annotations

import math

import numpy as np

from qagen.sources.episode import Episode

from . import camera
from .base import EpisodeReplay, ReplayError, SceneLayout, StateRow, object_type
from .objects import MOVABLE, REPLAY_MODEL_VERSION, id_position
from .scene import SceneState, _Obj

NAME = "geometry"
# ``near_objects``: the visibility rule widened by these margins (range and half-angle on every
# side of the frustum), so that an object never near is surely never seen despite the model's errors.
NEAR_RANGE_MARGIN = 0.3
NEAR_ANGLE_MARGIN_DEG = 10.0
_HEADINGS = {0: (0.0, 1.0), 90: (1.0, 0.0), 180: (0.0, -1.0), 270: (-1.0, 0.0)}
HORIZON_RANGE = (-30.0, 60.0)  # AI2-THOR's camera pitch limits


def follow_poses(ep: Episode) -> np.ndarray:
    """(L + 1, 5) array of x, y, z, rotation, horizon: state k is the pose low action k starts from."""
    ia = ep.init_action
    x, y, z, rot, hor = ia["x"], ia["y"], ia["z"], ia["rotation"] % 360, ia["horizon"]
    out = np.empty((len(ep.low_actions) + 1, 5), dtype=np.float64)
    for k, la in enumerate(ep.low_actions):
        out[k] = (x, y, z, rot, hor)
        a = la.action
        if a == "MoveAhead":
            heading = _HEADINGS.get(round(rot) % 360)
            if heading is None or abs(rot - round(rot)) > 1e-6:
                raise ReplayError(f"low action {k}: MoveAhead from rotation {rot:g} (not a multiple of 90)")
            mag = float(la.api.get("moveMagnitude", 0.25))
            x, z = x + heading[0] * mag, z + heading[1] * mag
        elif a == "RotateLeft":
            rot = (rot - 90) % 360
        elif a == "RotateRight":
            rot = (rot + 90) % 360
        elif a in ("LookDown", "LookUp"):
            hor = hor + (15 if a == "LookDown" else -15)
            if not HORIZON_RANGE[0] <= hor <= HORIZON_RANGE[1]:
                raise ReplayError(f"low action {k}: {a} to horizon {hor:g}, outside {HORIZON_RANGE}")
    out[-1] = (x, y, z, rot, hor)
    return out


class GeometryBackend:
    name = NAME

    def __init__(self, **_opts):
        pass

    @staticmethod
    def available() -> tuple[bool, str]:
        return True, "always available (no simulator needed)"

    def replay(self, episode: Episode, layout: SceneLayout) -> EpisodeReplay:
        return replay_episode(episode, layout)


# the interactions that change what can be seen (a toggle changes nothing the model tracks)
_CHANGES = frozenset({"PickupObject", "PutObject", "OpenObject", "CloseObject", "SliceObject"})


def _target(la) -> str | None:
    return la.receptacle_object_id if la.action == "PutObject" else la.object_id


def replay_episode(ep: Episode, layout: SceneLayout) -> EpisodeReplay:
    poses = follow_poses(ep)
    eye, cam = camera.frames(poses)
    scene = SceneState(ep, layout, poses)
    instances = scene_instances(scene)
    L = len(ep.low_actions)
    pairs, objs, carried, (tk, tc, ta) = _epoch_pairs(ep, scene, poses, eye)
    s_idx, o_idx, d_all, hidden = pairs
    ids = [o.oid for o in objs]
    a_obj = np.array([o.axes for o in objs]) if objs else np.zeros((0, 3, 3))
    # a camera's axes follow from its rotation and horizon alone: each state's camera is named
    # by the first state turned the same way, so that pairs_in_view sees which ones are alike
    firsts: dict[tuple[float, float], int] = {}
    same_cam = np.array([firsts.setdefault(t, k) for k, t in enumerate(map(tuple, poses[:, 3:5].tolist()))])
    rules = [
        (camera.VISIBILITY_DISTANCE + NEAR_RANGE_MARGIN, camera.FOV_DEG / 2 + NEAR_ANGLE_MARGIN_DEG),
        (camera.VISIBILITY_DISTANCE, camera.FOV_DEG / 2),
    ]
    in_view = camera.pairs_in_view(d_all, a_obj, cam, rules, same_cam[s_idx], o_idx)
    near, vis = np.flatnonzero(in_view[0]), np.flatnonzero(in_view[1] & ~hidden)
    targets, boxes = _target_pixels(tk, tc, ta, eye, cam, L + 1)
    near_ids = _per_state(s_idx[near], o_idx[near], ids, L + 1)
    vis_ids = _per_state(s_idx[vis], o_idx[vis], ids, L + 1)
    type_of = {o.oid: o.type for o in scene.objs.values()}  # object_type of each id
    rows = _state_rows(ep, poses, type_of, vis_ids, near_ids, carried, targets, boxes)
    return EpisodeReplay(
        ep.episode_id,
        ep.split,
        ep.scene,
        scene_inventory(ep, layout),
        NAME,
        tuple(rows),
        object_ids=instances,
        unplaced_types=tuple(sorted(set(scene_inventory(ep, layout)) - _placed_types(ep))),
        model_version=REPLAY_MODEL_VERSION,
    )


def _epoch_pairs(ep: Episode, scene: SceneState, poses, eye):
    """Plays the episode's interactions on ``scene`` and gives every (state, object) pair to test:
    ``(state, box, camera-to-object vector, hidden)`` arrays, the boxes' objects, what is carried
    in each state, and each interaction target's ``(state, centre, half-axes)`` lists."""
    L = len(ep.low_actions)
    tk, tc, ta = [], [], []  # state, box centre and half-axes of each interaction's target
    carried: list[tuple[str, ...]] = [()] * (L + 1)
    # Object positions only change at interactions: the states between two interactions (an
    # "epoch") see one snapshot of the scene. Every (state, object) pair of every epoch is then
    # tested in one pass, first against the widened rule, then the pairs near enough against the rule.
    st, obj, d, hid = [], [], [], []
    boxes: dict[int, int] = {}  # id(object) → its box: an object keeps its box while it moves
    objs: list[_Obj] = []
    start = 0
    interactions = [la.idx for la in ep.low_actions if la.object_id is not None]
    cuts = [la.idx + 1 for la in ep.low_actions if la.action in _CHANGES] + [L + 1]
    for end in cuts:
        if end <= start:
            continue
        live = scene.snapshot(trusted_only=True)  # what may be near; the hidden ones are never seen
        for o in live:
            if id(o) not in boxes:
                boxes[id(o)] = len(objs)
                objs.append(o)
        n = end - start
        st.append(np.repeat(np.arange(start, end), len(live)))
        obj.append(np.tile(np.array([boxes[id(o)] for o in live], dtype=np.int64), n))
        hid.append(np.tile(np.array([scene.hidden(o) for o in live], dtype=bool), n))
        centres = np.array([o.centre for o in live]) if live else np.zeros((0, 3))
        d.append((centres[None, :, :] - eye[start:end, None, :]).reshape(-1, 3))
        carried[start:end] = [tuple(scene.carried())] * n
        # the epoch's interactions: toggles, then the one that ends it
        for k in (i for i in interactions if start <= i < end):
            la = ep.low_actions[k]
            o = scene.objs.get(_target(la)) if _target(la) else None
            if o is not None and o.exists:
                tk.append(k)
                tc.append(o.centre)
                ta.append(o.axes)
            scene.apply(k, la.action, la.object_id, la.receptacle_object_id, poses[k])
        start = end
    pairs = (np.concatenate(st), np.concatenate(obj), np.concatenate(d), np.concatenate(hid))
    return pairs, objs, carried, (tk, tc, ta)


def _state_rows(
    ep: Episode, poses, type_of: dict, vis_ids, near_ids, carried, targets, boxes
) -> list[StateRow]:
    """One StateRow per state (the last one's action "End"); the held object counts as seen."""
    L = len(ep.low_actions)
    rows = []
    types_of: dict[tuple[str, ...], tuple[str, ...]] = {}  # neighbouring states mostly see the same set
    for k, (x, y, z, rotation, horizon) in enumerate(poses.tolist()):
        la = ep.low_actions[k] if k < L else None
        seen, close = vis_ids[k], near_ids[k]
        if carried[k]:  # the held object (and what it holds) counts as visible
            seen, close = tuple(sorted(seen + carried[k])), tuple(sorted(close + carried[k]))
        if seen not in types_of:
            types_of[seen] = tuple(sorted({type_of[i] for i in seen}))
        rows.append(
            StateRow(
                state_idx=k,
                high_idx=la.high_idx if la else ep.low_actions[-1].high_idx,
                action=la.action if la else "End",
                x=x,
                y=y,
                z=z,
                rotation=rotation,
                horizon=horizon,
                visible_object_ids=seen,
                visible_types=types_of[seen],
                target_xy=targets[k],
                target_bbox=boxes[k],
                near_object_ids=close,
            )
        )
    return rows


def _target_pixels(tk, tc, ta, eye, cam, n):
    """Per state: the target centre's pixel and the target's frame-clipped pixel box (or None)."""
    targets: list[tuple[float, float] | None] = [None] * n
    boxes: list[tuple[float, ...] | None] = [None] * n
    if not tk:
        return targets, boxes
    k = np.array(tk)
    centres = np.array(tc)
    uv = camera.project_at(centres, eye[k], cam[k]).round(2).tolist()
    bb = camera.project_boxes(centres, np.array(ta), eye[k], cam[k]).round(2).tolist()
    for i, s in enumerate(tk):
        if all(math.isfinite(v) for v in uv[i]):
            targets[s] = tuple(uv[i])
        b = bb[i]
        if all(math.isfinite(v) for v in b) and b[2] > b[0] and b[3] > b[1]:
            boxes[s] = tuple(b)
    return targets, boxes


def _per_state(s_idx: np.ndarray, o_idx: np.ndarray, ids: list[str], n: int) -> list[tuple[str, ...]]:
    """Pairs (ordered by state, then id) → one sorted tuple of ids per state."""
    bounds = np.searchsorted(s_idx, np.arange(n + 1)).tolist()
    names = [ids[i] for i in o_idx.tolist()]
    return [tuple(names[bounds[k] : bounds[k + 1]]) for k in range(n)]


def scene_instances(scene: SceneState) -> tuple[str, ...]:
    """Every object instance placed at the start of the episode (a known position), sorted."""
    return tuple(sorted(scene.objs))


def _placed_types(ep: Episode) -> set[str]:
    """Types the replay knows every instance of: the movable types of ``object_poses`` (it lists
    every pickupable object AI2-THOR placed). A static type is known only where the plan or
    ``-openable.json`` names an instance, so another instance may lie anywhere."""
    return {p.object_type for p in ep.object_poses}


def scene_inventory(ep: Episode, layout: SceneLayout) -> tuple[str, ...]:
    """The layout's ``-objects.json`` types plus every type in ``object_poses``."""
    return tuple(sorted(set(layout.object_types) | {p.object_type for p in ep.object_poses}))


def receptacle_views(layout: SceneLayout, agent_y: float) -> list[tuple[str, bool]]:
    """For each receptacle of ``-openable.json``: is it visible from the pose ALFRED stored for it?"""
    out = []
    for oid, (x, z, rot, hor) in sorted(layout.openable.items()):
        pos = id_position(oid)
        if pos is None:
            out.append((oid, False))
            continue
        t = object_type(oid)
        o = _Obj(oid, t, np.array(pos), (0.0, float(rot) % 360, 0.0), t in MOVABLE)
        pose = np.array([[x, agent_y, z, rot % 360, hor]])
        vis = camera.boxes_visible(o.centre[None, :], o.axes[None], pose)
        out.append((oid, bool(vis[0, 0])))
    return out
