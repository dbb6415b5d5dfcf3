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

import numpy as np

from qagen.sources.episode import Episode

from . import camera
from .base import EpisodeReplay, ReplayError, SceneLayout, object_type
from .objects import MOVABLE, REPLAY_MODEL_VERSION, id_position
from .scene import SceneState, _Obj
from .tables import StateColumns, StateRows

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
    columns = _columns(ep, poses, scene, ids, (s_idx[vis], o_idx[vis]), (s_idx[near], o_idx[near]), carried,
                       _target_pixels(tk, tc, ta, eye, cam, L + 1))
    return EpisodeReplay(
        ep.episode_id,
        ep.split,
        ep.scene,
        scene_inventory(ep, layout),
        NAME,
        StateRows(columns),
        object_ids=instances,
        unplaced_types=tuple(sorted(set(scene_inventory(ep, layout)) - _placed_types(ep))),
        model_version=REPLAY_MODEL_VERSION,
        columns=columns,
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
    start = 0
    interactions = [la.idx for la in ep.low_actions if la.object_id is not None]
    cuts = [la.idx + 1 for la in ep.low_actions if la.action in _CHANGES] + [L + 1]
    objs: list[_Obj] = []
    for end in cuts:
        if end <= start:
            continue
        # what may be near, by id; the hidden ones are never seen (an object keeps its number while it moves)
        objs, live, hidden, centres = scene.view()
        n = end - start
        st.append(np.repeat(np.arange(start, end), len(live)))
        obj.append(np.tile(live, n))
        hid.append(np.tile(hidden, n))
        d.append((centres[live][None, :, :] - eye[start:end, None, :]).reshape(-1, 3))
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


def _columns(ep: Episode, poses, scene: SceneState, ids: list[str], vis, near, carried,
             targets) -> StateColumns:
    """The states as columns: each state's visible and near objects (the (state, box) pairs in view,
    ordered by state then id) with the held object and what it holds, which count as seen; the
    visible types; the last state's action "End"."""
    n = len(ep.low_actions) + 1
    names = list(ids)
    code = {i: j for j, i in enumerate(names)}
    cs, co = [], []  # (state, object) of what is carried
    for k, held in enumerate(carried):
        for i in held:
            if i not in code:
                code[i] = len(names)
                names.append(i)
            cs.append(k)
            co.append(code[i])
    rank = np.empty(len(names), np.int64)
    rank[sorted(range(len(names)), key=names.__getitem__)] = np.arange(len(names))
    of_type = [scene.objs[i].type for i in names]
    types = sorted(set(of_type))
    t_code = {t: j for j, t in enumerate(types)}
    t_rank = np.array([t_code[t] for t in of_type], np.int64).reshape(-1)
    carried_s, carried_o = np.array(cs, np.int64), np.array(co, np.int64)
    out = []
    for s_idx, o_idx in (vis, near):
        s_all, o_all = np.concatenate([s_idx, carried_s]), np.concatenate([o_idx, carried_o])
        order = np.lexsort((rank[o_all], s_all))
        out.append((s_all[order], o_all[order]))
    (vs, vo), (ns, no) = out
    # a state's types, sorted and unique: its (state, type) keys sorted, each once
    keys = np.sort(vs * max(len(types), 1) + t_rank[vo])
    keys = keys[np.concatenate([[True], keys[1:] != keys[:-1]])] if len(keys) else keys
    lows = ep.low_actions
    high = np.array([la.high_idx for la in lows] + [lows[-1].high_idx], np.int32)
    return StateColumns(
        ep.episode_id, ep.split, poses, high, [la.action for la in lows] + ["End"], names, types,
        (vo, np.bincount(vs, minlength=n)),
        (keys % max(len(types), 1), np.bincount(keys // max(len(types), 1), minlength=n)),
        (no, np.bincount(ns, minlength=n)), *targets,
    )


def _target_pixels(tk, tc, ta, eye, cam, n) -> tuple[np.ndarray, np.ndarray]:
    """Per state: the target centre's pixel (n, 2) and the target's frame-clipped pixel box (n, 4),
    NaN where a state has none (or it is behind the camera, or misses the frame)."""
    uv, bb = np.full((n, 2), np.nan), np.full((n, 4), np.nan)
    if not tk:
        return uv, bb
    k = np.array(tk)
    centres = np.array(tc)
    at = camera.project_at(centres, eye[k], cam[k]).round(2)
    box = camera.project_boxes(centres, np.array(ta), eye[k], cam[k]).round(2)
    ok = np.isfinite(at).all(axis=1)
    fits = np.isfinite(box).all(axis=1) & (box[:, 2] > box[:, 0]) & (box[:, 3] > box[:, 1])
    uv[k[ok]], bb[k[fits]] = at[ok], box[fits]  # a low action is its own state: k has no repeats
    return uv, bb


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
