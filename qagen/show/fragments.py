"""The HTML pieces of an episode's page and of the index: escaped text, templates filled in, and
the rows of its tables (questions with their evidence, objects by type, the plan, fidelity)."""

from __future__ import annotations

import html
import re
from collections import Counter, defaultdict
from importlib import resources

from qagen.plumbing.qtypes import names, order


def ranges(steps: list[int]) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for k in steps:
        if out and k == out[-1][1] + 1:
            out[-1] = (out[-1][0], k)
        else:
            out.append((k, k))
    return out


def step_links(steps: list[int]) -> str:
    return ", ".join(
        f'<a href="#step={a}">{a}</a>' + (f'–<a href="#step={b}">{b}</a>' if b > a else "")
        for a, b in ranges(steps)
    )


def esc(s) -> str:
    return html.escape(str(s), quote=True)


def fill_template(name: str, **fields: object) -> str:
    """A package template with every ``{{field}}`` replaced (``{{`` never occurs in CSS or JS)."""
    text = (resources.files("qagen") / "templates" / name).read_text(encoding="utf-8")
    missing = set(re.findall(r"\{\{(\w+)\}\}", text)) - set(fields)
    if missing:
        raise KeyError(f"template {name}: no value for {sorted(missing)}")
    return re.sub(r"\{\{(\w+)\}\}", lambda m: str(fields[m.group(1)]), text)


def question_rows(
    qs: list[dict], steps_of: dict[str, list[int]], types: dict[str, str], high_states: dict[int, list[int]]
) -> str:
    parts = []
    for q in qs:
        evidence = ""
        if q["high_idx"] >= 0:  # the plan step the question names
            evidence = f"plan step {q['high_idx']}: states {step_links(high_states.get(q['high_idx'], []))}"
        if q["annotation_idx"] >= 0:
            evidence += f"{'; ' if evidence else ''}annotation {q['annotation_idx']}"
        if q["objects"]:
            bits = []
            for t in q["objects"]:
                st = steps_of.get(t)
                bits.append(
                    f"<b>{esc(t)}</b> seen at steps {step_links(st)}"
                    if st
                    else f"<b>{esc(t)}</b> never seen ({esc(types.get(t, 'not in scene'))})"
                    if t in types
                    else f"<b>{esc(t)}</b> never seen (not in this scene)"
                )
            evidence = "<br>".join(bits)
        choices = " | ".join(esc(c) for c in q["choices"] or ())
        parts.append(
            f'<tr data-qid="{esc(q["question_id"])}"><td class="q">{esc(q["question"])}</td>'
            f'<td class="a">{esc(q["answer"])}</td><td>{choices}</td><td class="ev">{evidence}</td></tr>'
        )
    return "\n".join(parts)


def type_table(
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
            f'<tr class="{"absent" if t not in types else st}"><td>{esc(t)}</td><td>{st}</td>'
            f"<td>{placed.get(t, 0)}</td><td>{step_links(steps_of[t]) if steps_of.get(t) else ''}</td>"
            f"<td>{'; '.join(esc(a) for a, _ in asked[t])}{note}</td></tr>"
        )
    return "\n".join(rows), conflicts


def object_rects(objs: list[dict], frame) -> str:
    """The map overlay's rectangle per object, which the script colours at each step."""
    return "\n".join(
        f'<rect class="o" data-i="{i}" x="{frame.px(o["x"] - o["hx"], 0)[0]}" '
        f'y="{frame.px(0, o["z"] + o["hz"])[1]}" width="{round(2 * o["hx"] * frame.scale, 1)}" '
        f'height="{round(2 * o["hz"] * frame.scale, 1)}">'
        f"<title>{esc(o['id'])} · {o['status']}</title></rect>"
        for i, o in enumerate(objs)
    )


def question_groups(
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
                f"{question_rows(qs, steps_of, types, high_states)}</table></section>"
            )
    return "\n".join(groups)


def summary_paragraphs(questions: list[dict]) -> str:
    return "\n".join(
        f'<p data-qid="{esc(q["question_id"])}"><b>{q["qtype"].replace("_", " ")}</b> '
        + (f"(annotation {q['annotation_idx']})" if q["annotation_idx"] >= 0 else "(the plan)")
        + f": {esc(q['answer'])}</p>"
        for qt in ("long_summary", "short_summary")
        for q in questions
        if q["qtype"] == qt
    )


def annotation_items(ep) -> str:
    return "\n".join(
        f'<li><b>{esc(a.task_desc)}</b><ol start="0">'
        + "".join(f"<li>{esc(d)}</li>" for d in a.high_descs)
        + "</ol></li>"
        for a in ep.annotations
    )


def plan_items(ep, high_starts: list[int]) -> str:
    """The plan's steps, each a link to the state where it starts."""
    return "\n".join(
        f'<li><a href="#step={high_starts[i] if i < len(high_starts) else 0}">{esc(h.action)}'
        f"</a> {esc(' '.join(h.args))}</li>"
        for i, h in enumerate(ep.high_pddl)
    )


def fidelity_rows(panels: list[dict]) -> str:
    return "".join(
        f'<tr><td><a href="#step={p["step"]}">{p["step"]}</a></td><td>{esc(p["action"])}</td>'
        f"<td>{esc(p['target'])}</td><td>{esc(p['score'])}</td>"
        f"<td>{'yes' if p['mask'] is not None else 'not found'}</td></tr>"
        for p in panels
    )


def index_rows(entries: list[dict]) -> str:
    """The index page's table rows, by split, room type and episode id."""
    order = {"train": 0, "valid_seen": 1, "valid_unseen": 2}
    rows = sorted(entries, key=lambda e: (order.get(e["split"], 9), e["room"], e["episode_id"]))
    return "\n".join(
        f"<tr><td>{e['split']}</td><td>{e['room']}</td><td>{esc(e['scene'])}</td><td>{esc(e['task_type'])}</td>"
        f'<td><a href="{esc(e["episode_id"])}/index.html">{esc(e["episode_id"])}</a></td>'
        f"<td>{e['states']}</td><td>{e['questions']}</td>"
        f"<td>{e['seen']} / {e['unseen']} / {e['uncertain']}</td>"
        f"<td>{e['rule']}</td><td>{e['conflicts']}</td></tr>"
        for e in rows
    )
