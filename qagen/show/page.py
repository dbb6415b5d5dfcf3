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

import html
import re
from collections import Counter, defaultdict
from importlib import resources

import numpy as np
import orjson

from qagen.corpus.visibility import SURELY_SEEN, SURELY_UNSEEN, UNCERTAIN, Visibility
from qagen.plumbing.qtypes import names, order
from qagen.plumbing.text import object_type
from replay.camera import FOV_DEG, VISIBILITY_DISTANCE

from .draw import draw_fidelity, draw_map, fidelity_panels, map_frame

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


def _ranges(steps: list[int]) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for k in steps:
        if out and k == out[-1][1] + 1:
            out[-1] = (out[-1][0], k)
        else:
            out.append((k, k))
    return out


def _step_links(steps: list[int]) -> str:
    return ", ".join(
        f'<a href="#step={a}">{a}</a>' + (f'–<a href="#step={b}">{b}</a>' if b > a else "")
        for a, b in _ranges(steps)
    )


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


def _esc(s) -> str:
    return html.escape(str(s), quote=True)


def fill_template(name: str, **fields: object) -> str:
    """A package template with every ``{{field}}`` replaced (``{{`` never occurs in CSS or JS)."""
    text = (resources.files("qagen") / "templates" / name).read_text(encoding="utf-8")
    missing = set(re.findall(r"\{\{(\w+)\}\}", text)) - set(fields)
    if missing:
        raise KeyError(f"template {name}: no value for {sorted(missing)}")
    return re.sub(r"\{\{(\w+)\}\}", lambda m: str(fields[m.group(1)]), text)


def _question_rows(
    qs: list[dict], steps_of: dict[str, list[int]], types: dict[str, str], high_states: dict[int, list[int]]
) -> str:
    parts = []
    for q in qs:
        evidence = ""
        if q["high_idx"] >= 0:  # the plan step the question names
            evidence = f"plan step {q['high_idx']}: states {_step_links(high_states.get(q['high_idx'], []))}"
        if q["annotation_idx"] >= 0:
            evidence += f"{'; ' if evidence else ''}annotation {q['annotation_idx']}"
        if q["objects"]:
            bits = []
            for t in q["objects"]:
                st = steps_of.get(t)
                bits.append(
                    f"<b>{_esc(t)}</b> seen at steps {_step_links(st)}"
                    if st
                    else f"<b>{_esc(t)}</b> never seen ({_esc(types.get(t, 'not in scene'))})"
                    if t in types
                    else f"<b>{_esc(t)}</b> never seen (not in this scene)"
                )
            evidence = "<br>".join(bits)
        choices = " | ".join(_esc(c) for c in q["choices"] or ())
        parts.append(
            f'<tr data-qid="{_esc(q["question_id"])}"><td class="q">{_esc(q["question"])}</td>'
            f'<td class="a">{_esc(q["answer"])}</td><td>{choices}</td><td class="ev">{evidence}</td></tr>'
        )
    return "\n".join(parts)


def _type_rows(
    questions: list[dict], types: dict[str, str], placed: Counter, steps_of: dict[str, list[int]]
) -> tuple[str, int]:
    """The objects-by-type table, and how many types the corpus asks about against the replay's
    word: as present though never seen, or as absent though in the scene and not surely unseen."""
    asked: dict[str, list[tuple[str, bool]]] = defaultdict(list)
    for q in questions:
        if q["qtype"] == "object_yes_no":
            asked[q["objects"][0]].append((f"yes/no → {q['answer']}", q["answer"] == "yes"))
        elif q["qtype"] == "object_either_or":
            for t, c in zip(q["objects"], q["choices"], strict=False):
                yes = c == q["answer"]
                asked[t].append(("either/or: " + ("the answer" if yes else "the other option"), yes))
    order = ["seen", "unseen", "uncertain", "not in scene"]
    rows, conflicts = [], 0
    for t in sorted(set(types) | set(asked), key=lambda t: (order.index(types.get(t, "not in scene")), t)):
        st = types.get(t, "not in scene")
        bad = any(yes and st != "seen" or not yes and t in types and st != "unseen" for _, yes in asked[t])
        conflicts += bad
        note = ' <b class="conflict">⚠ against the replay</b>' if bad else ""
        rows.append(
            f'<tr class="{"absent" if t not in types else st}"><td>{_esc(t)}</td><td>{st}</td>'
            f"<td>{placed.get(t, 0)}</td><td>{_step_links(steps_of[t]) if steps_of.get(t) else ''}</td>"
            f"<td>{'; '.join(_esc(a) for a, _ in asked[t])}{note}</td></tr>"
        )
    return "\n".join(rows), conflicts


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
    type_rows, conflicts = _type_rows(inp.questions, types, Counter(o["type"] for o in objs), steps_of)
    html_text = fill_template(
        "show.html",
        title=_esc(f"{ep.episode_id} · {ep.scene} · {ep.task_type}"),
        episode_id=_esc(ep.episode_id),
        split=_esc(ep.split),
        scene=_esc(ep.scene),
        room=room_of(ep.scene),
        task_type=_esc(ep.task_type),
        task_path=_esc(ep.task_path),
        backend=_esc(inp.backend or "unknown"),
        rule=_esc(rule),
        conflicts=conflicts,
        n_states=len(states),
        last=len(states) - 1,
        n_questions=len(inp.questions),
        cone=f"{FOV_DEG:g}° wide, {VISIBILITY_DISTANCE:g} m",
        map_w=frame.width,
        map_h=frame.height,
        rects=_object_rects(objs, frame),
        type_rows=type_rows,
        groups=_question_groups(inp.questions, steps_of, types, high_states),
        summaries=_summaries(inp.questions),
        annotations=_annotations(ep),
        plan=_plan(ep, high_starts),
        fidelity_rows=_fidelity_rows(panels),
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


def _object_rects(objs: list[dict], frame) -> str:
    """The map overlay's rectangle per object, which the script colours at each step."""
    return "\n".join(
        f'<rect class="o" data-i="{i}" x="{frame.px(o["x"] - o["hx"], 0)[0]}" '
        f'y="{frame.px(0, o["z"] + o["hz"])[1]}" width="{round(2 * o["hx"] * frame.scale, 1)}" '
        f'height="{round(2 * o["hz"] * frame.scale, 1)}">'
        f"<title>{_esc(o['id'])} · {o['status']}</title></rect>"
        for i, o in enumerate(objs)
    )


def _question_groups(
    questions: list[dict],
    steps_of: dict[str, list[int]],
    types: dict[str, str],
    high_states: dict[int, list[int]],
) -> str:
    """A table per question type (in the registry's order, :mod:`qagen.plumbing.qtypes`, so a type
    registered at run time, as the extended config's are while its folder is read, is shown after
    the nine; a type without a record after those, by name) with its questions; summaries apart."""
    groups = []
    summaries = set(names(category="summary"))
    for qt in order({q["qtype"] for q in questions}):
        qs = [q for q in questions if q["qtype"] == qt]
        if qt not in summaries:
            groups.append(
                f'<section class="qtype" data-qtype="{qt}"><h3>{qt} <small>({len(qs)})</small></h3>'
                "<table><tr><th>question</th><th>answer</th><th>choices</th><th>evidence</th></tr>"
                f"{_question_rows(qs, steps_of, types, high_states)}</table></section>"
            )
    return "\n".join(groups)


def _summaries(questions: list[dict]) -> str:
    return "\n".join(
        f'<p data-qid="{_esc(q["question_id"])}"><b>{q["qtype"].replace("_", " ")}</b> '
        + (f"(annotation {q['annotation_idx']})" if q["annotation_idx"] >= 0 else "(the plan)")
        + f": {_esc(q['answer'])}</p>"
        for qt in ("long_summary", "short_summary")
        for q in questions
        if q["qtype"] == qt
    )


def _annotations(ep) -> str:
    return "\n".join(
        f'<li><b>{_esc(a.task_desc)}</b><ol start="0">'
        + "".join(f"<li>{_esc(d)}</li>" for d in a.high_descs)
        + "</ol></li>"
        for a in ep.annotations
    )


def _plan(ep, high_starts: list[int]) -> str:
    """The plan's steps, each a link to the state where it starts."""
    return "\n".join(
        f'<li><a href="#step={high_starts[i] if i < len(high_starts) else 0}">{_esc(h.action)}'
        f"</a> {_esc(' '.join(h.args))}</li>"
        for i, h in enumerate(ep.high_pddl)
    )


def _fidelity_rows(panels: list[dict]) -> str:
    return "".join(
        f'<tr><td><a href="#step={p["step"]}">{p["step"]}</a></td><td>{_esc(p["action"])}</td>'
        f"<td>{_esc(p['target'])}</td><td>{_esc(p['score'])}</td>"
        f"<td>{'yes' if p['mask'] is not None else 'not found'}</td></tr>"
        for p in panels
    )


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


def index_rows(entries: list[dict]) -> str:
    """The index page's table rows, by split, room type and episode id."""
    order = {"train": 0, "valid_seen": 1, "valid_unseen": 2}
    rows = sorted(entries, key=lambda e: (order.get(e["split"], 9), e["room"], e["episode_id"]))
    return "\n".join(
        f"<tr><td>{e['split']}</td><td>{e['room']}</td><td>{_esc(e['scene'])}</td><td>{_esc(e['task_type'])}</td>"
        f'<td><a href="{_esc(e["episode_id"])}/index.html">{_esc(e["episode_id"])}</a></td>'
        f"<td>{e['states']}</td><td>{e['questions']}</td>"
        f"<td>{e['seen']} / {e['unseen']} / {e['uncertain']}</td>"
        f"<td>{e['rule']}</td><td>{e['conflicts']}</td></tr>"
        for e in rows
    )
