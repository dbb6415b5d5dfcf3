"""The page of one episode: objects and their status, the interaction evidence, the HTML.

Objects are coloured by what the corpus may do with them:

- *seen*: visible in some state (never inferred inside a closed container then) — its type may
  be asked as a positive;
- *surely unseen*: in the scene but in no state's ``near_objects`` (the replay's widened
  visibility rule, where only a closed trusted container hides) — its type may be a negative in
  its own scene;
- *uncertain*: came near but was never visible, or the replay has no ``near_objects`` column
  (replays before it): such an in-scene type is never asked about.

A type's status is ``Visibility.state``, the rule the corpus asks by.

The page says which of these rules its replay allowed. Positions are where the geometry backend
places each object at the start of the episode (``replay.geometry.SceneState``).
"""

from __future__ import annotations

from collections import Counter, defaultdict

import numpy as np
import orjson

from qagen.corpus.visibility import SURELY_SEEN, SURELY_UNSEEN, UNCERTAIN, Visibility
from qagen.plumbing.text import object_type
from replay.camera import FOV_DEG, VISIBILITY_DISTANCE

from .draw import draw_fidelity, draw_map, fidelity_panels, map_frame
from .fragments import (
    annotation_items,
    esc,
    fidelity_rows,
    fill_template,
    object_rects,
    plan_items,
    question_groups,
    summary_paragraphs,
    type_table,
)

RULE_NEAR = (
    "near_objects: an object in no state's near_objects (the replay's widened visibility rule) is "
    "surely unseen; one that came near but was never visible is uncertain"
)
RULE_NONE = (
    "no near_objects column in this replay: an unseen object cannot be told surely unseen, so every "
    "unseen object is shown uncertain (this replay's corpus asks no in-scene type as a negative)"
)
ROOMS = {0: "kitchen", 2: "living room", 3: "bedroom", 4: "bathroom"}


def room_of(scene: str) -> str:
    num = scene.removeprefix("FloorPlan")
    return ROOMS.get(int(num) // 100, "room") if num.isdigit() else "room"


def _drawn_id(oid: str, drawn: dict | set) -> str:
    """The drawn object an id stands for: itself, else its parent ("Apple|...|AppleSliced_1" is
    drawn where its apple is)."""
    return oid if oid in drawn else "|".join(oid.split("|")[:4])


def _indices(ids: list[str], index: dict[str, int]) -> list[int]:
    return sorted({index[d] for d in (_drawn_id(i, index) for i in ids) if d in index})


def _visible_types(ids: list[str], index: dict[str, int]) -> list[list]:
    """[type, how many ids, whether any of them is drawn] per visible type."""
    n: Counter = Counter()
    drawn: set[str] = set()
    for i in ids:
        n[object_type(i)] += 1
        if _drawn_id(i, index) in index:
            drawn.add(object_type(i))
    return [[t, n[t], t in drawn] for t in sorted(n)]


def scene_objects(inp) -> tuple[list[dict], dict[str, str], str]:
    """Every object with a known position (as the geometry backend places it at the start), its
    status, each inventory type's status (seen / unseen / uncertain), and the rule that decided."""
    from replay.geometry import SceneState, follow_poses
    from replay.objects import OPENABLE

    state = SceneState(inp.episode, inp.layout, follow_poses(inp.episode))
    has_near = any(s.get("near_objects") is not None for s in inp.states)
    seen = {_drawn_id(i, state.objs) for s in inp.states for i in s["visible_object_ids"] or ()}
    near = {_drawn_id(i, state.objs) for s in inp.states for i in s.get("near_objects") or ()}
    objs = []
    for oid in sorted(state.objs):
        o = state.objs[oid]
        status = "seen" if oid in seen else "unseen" if has_near and oid not in near else "uncertain"
        objs.append(
            {
                "id": oid,
                "type": o.type,
                "label": o.type,
                "x": float(o.centre[0]),
                "z": float(o.centre[2]),
                "hx": float(o.half[0]),
                "hz": float(o.half[2]),
                "movable": o.movable,
                "container": o.type in OPENABLE,
                "inside": o.container is not None,
                "status": status,
            }
        )
    by_type: dict[str, set[str]] = defaultdict(set)
    for o in objs:
        by_type[o["type"]].add(o["status"])
    # each type's state is the one the corpus asks by (Visibility.state), from the same tables
    seen_types = frozenset(t for s in inp.states for t in s["visible_types"] or ())
    near_types = frozenset(object_type(i) for s in inp.states for i in s.get("near_objects") or ())
    placed = {p.object_type for p in inp.episode.object_poses}
    vis = Visibility(inp.episode.episode_id, seen_types, frozenset(inp.inventory),
                     near=near_types | seen_types if has_near else None,
                     unplaced=frozenset(set(inp.inventory) - placed), scene_name=inp.episode.scene)
    label = {SURELY_SEEN: "seen", SURELY_UNSEEN: "unseen", UNCERTAIN: "uncertain"}
    types = {t: label[vis.state(t)] for t in sorted(set(inp.inventory) | seen_types | set(by_type))}
    return objs, types, RULE_NEAR if has_near else RULE_NONE


def render(inp) -> tuple[str, dict[str, bytes], dict]:
    """The page's HTML, its image files (name → bytes) and its entry in an index page."""
    ep, states = inp.episode, inp.states
    objs, types, rule = scene_objects(inp)
    frame, high_starts, panels, files = _images(inp, objs)
    steps_of, high_states = _steps_by_type_and_plan_step(states)
    data = {
        "states": _step_data(inp, objs, frame),
        "high": [{"i": h.high_idx, "a": h.action, "args": list(h.args)} for h in ep.high_pddl],
        "radius": round(VISIBILITY_DISTANCE * frame.scale, 1),
        "fov": round(FOV_DEG),
        "objects": [[o["type"], o["status"]] for o in objs],
    }
    type_rows, conflicts = type_table(inp.questions, types, Counter(o["type"] for o in objs), steps_of)
    html_text = fill_template(
        "show.html",
        title=esc(f"{ep.episode_id} · {ep.scene} · {ep.task_type}"),
        episode_id=esc(ep.episode_id),
        split=esc(ep.split),
        scene=esc(ep.scene),
        room=room_of(ep.scene),
        task_type=esc(ep.task_type),
        task_path=esc(ep.task_path),
        backend=esc(inp.backend or "unknown"),
        rule=esc(rule),
        conflicts=conflicts,
        n_states=len(states),
        last=len(states) - 1,
        n_questions=len(inp.questions),
        cone=f"{FOV_DEG:g}° wide, {VISIBILITY_DISTANCE:g} m",
        map_w=frame.width,
        map_h=frame.height,
        rects=object_rects(objs, frame),
        type_rows=type_rows,
        groups=question_groups(inp.questions, steps_of, types, high_states),
        summaries=summary_paragraphs(inp.questions),
        annotations=annotation_items(ep),
        plan=plan_items(ep, high_starts),
        fidelity_rows=fidelity_rows(panels),
        fidelity_img='<img src="fidelity.png" alt="recorded vs projected targets">'
        if panels
        else "<p>No interactions in this episode.</p>",
        data=orjson.dumps(data).decode().replace("</", "<\\/"),
    )
    return html_text, files, _index_entry(inp, types, rule, conflicts)


def _images(inp, objs: list[dict]) -> tuple:
    """The map's frame (metres → pixels, around the floor grid, the path and every object), the
    states where a plan step starts, the interaction panels, and the images: map.png, and
    fidelity.png when the episode interacts with anything."""
    states = inp.states
    path = np.array([[s["x"], s["z"]] for s in states])
    corners = [
        [o["x"] + sx * o["hx"], o["z"] + sz * o["hz"]] for o in objs for sx in (-1, 1) for sz in (-1, 1)
    ]
    frame = map_frame(np.concatenate([inp.grid, path, np.array(corners).reshape(-1, 2)]))
    high_starts = [k for k, s in enumerate(states) if k == 0 or s["high_idx"] != states[k - 1]["high_idx"]]
    interactions = [la.idx for la in inp.episode.low_actions if la.object_id is not None]
    files = {"map.png": draw_map(frame, inp.grid, objs, path, high_starts, interactions)}
    panels = fidelity_panels(inp)
    if panels:
        files["fidelity.png"] = draw_fidelity(panels)
    return frame, high_starts, panels, files


def _step_data(inp, objs: list[dict], frame) -> list[dict]:
    """Per state, what the page's script draws and lists: the pose (in metres and on the map), the
    action and its target, the visible and near objects (by their index in ``objs``) and the
    containers open at that step."""
    ep = inp.episode
    index = {o["id"]: i for i, o in enumerate(objs)}
    opened: set[str] = set()
    out = []
    for k, s in enumerate(inp.states):
        vis = s["visible_object_ids"] or []
        near = s.get("near_objects")
        la = ep.low_actions[k] if k < len(ep.low_actions) else None
        px, py = frame.px(s["x"], s["z"])
        vis_i = _indices(vis, index)
        out.append(
            {
                "h": s["high_idx"],
                "a": s["action"],
                "px": px,
                "py": py,
                "rot": s["rotation"],
                "hor": s["horizon"],
                "x": s["x"],
                "z": s["z"],
                "t": _target(la),
                "vis": vis_i,
                "n": len(vis),
                "vt": _visible_types(vis, index),
                "near": None if near is None else sorted(set(_indices(near, index)) - set(vis_i)),
                "open": sorted(opened),
            }
        )
        if la and la.action in ("OpenObject", "CloseObject"):
            (opened.add if la.action == "OpenObject" else opened.discard)(la.object_id)
    return out


def _target(la) -> str:
    """The object a low action acts on: where it puts, for a put."""
    if la is None:
        return ""
    return (la.receptacle_object_id if la.action == "PutObject" else la.object_id) or ""


def _steps_by_type_and_plan_step(states: list[dict]) -> tuple[dict[str, list[int]], dict[int, list[int]]]:
    """The states in which each object type is visible, and the states of each plan step."""
    steps_of: dict[str, list[int]] = defaultdict(list)
    high_states: dict[int, list[int]] = defaultdict(list)
    for k, s in enumerate(states):
        high_states[s["high_idx"]].append(k)
        for t in s["visible_types"] or ():
            steps_of[t].append(k)
    return steps_of, high_states


def _index_entry(inp, types: dict[str, str], rule: str, conflicts: int) -> dict:
    """The episode's row in an index page."""
    ep, status = inp.episode, Counter(types.values())
    return {
        "episode_id": ep.episode_id,
        "split": ep.split,
        "scene": ep.scene,
        "room": room_of(ep.scene),
        "task_type": ep.task_type,
        "states": len(inp.states),
        "questions": len(inp.questions),
        "seen": status["seen"],
        "unseen": status["unseen"],
        "uncertain": status["uncertain"],
        "rule": "near_objects" if rule == RULE_NEAR else "none",
        "conflicts": conflicts,
    }

