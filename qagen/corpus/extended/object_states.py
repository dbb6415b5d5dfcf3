"""Object states: "did you heat / cool / clean / slice the <object>?" and "what did you take out
of the <container>?".

A "yes" is a plan step of that verb on the object; a "no" names another object of the same
episode the robot picked up, which no step of that verb changed and which the low-level actions
never put where the change happens (a microwave heats, a fridge cools, a sink basin cleans) nor
sliced. A unit is one question keyed by the room type and its text, so within a split every
such question is a "yes" as often as a "no".

"what did you take out of the <container>?": the expert opened a container and, without moving
or closing it, picked up an object (it came out of the last container it opened there). Asked
only where the question has one right answer: every opening of that container type in the
episode was of one instance, exactly one object came out of it, and the replay saw it come out
(out of view in the state the container was opened from, in view when picked up: the opening
showed it). The answer is that object's type with its article.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from qagen.corpus.qtypes import QType
from qagen.corpus.questions import QA, CheckContext, Context, NoQuestion
from qagen.corpus.questions.base import EvidenceContext
from qagen.plumbing.qtypes import OWN_CAP, QTypeSpec
from qagen.plumbing.templates import Template
from qagen.plumbing.text import object_type, object_words, step_text, with_article, words_of_type

from .base import ExtendedType, Unit, flat

# verb -> (plan action, where the low-level actions make the change)
CHANGES = {
    "heat": ("HeatObject", ("microwave",)),
    "cool": ("CoolObject", ("fridge",)),
    "clean": ("CleanObject", ("sinkbasin", "sink", "bathtubbasin", "bathtub")),
    "slice": ("SliceObject", ()),
}
# The two types' questions: written by the generators, read back by the checks.
STATE = Template("did you {verb} the {object}?", {"verb": tuple(CHANGES)})
TAKE = Template("what did you take out of the {container}?")


def handled(facts) -> list[str]:
    """The plan names (lower-case types) of the objects the robot picked up, sorted: the plan's
    pickups and the low-level ones, state-change types (slices) left out."""
    names = {s.args[0] for s in facts.steps if s.verb == "PickupObject"}
    for a in facts.episode.low_actions:
        if a.action == "PickupObject" and a.object_id:
            names.add(object_type(a.object_id).lower())
    return sorted(n for n in names if not n.endswith(("sliced", "cracked")))


def changed(facts, verb: str, obj: str, known) -> bool | int | None:
    """The high_idx of a plan step of ``verb`` that changed ``obj``; False where nothing did, for
    sure; None where a low-level action may have (``obj`` put where the change happens, or sliced)."""
    action, places = CHANGES[verb]
    step = next((s for s in facts.steps if s.verb == action and s.args[0] == obj), None)
    if step is not None:
        return step.high_idx
    maybe = [step_text("PutObject", [obj, p], known) for p in places]
    if verb == "slice":
        maybe.append(step_text("SliceObject", [obj], known))
    return None if any(m in facts.done for m in maybe) else False


def state_units(ctx: Context) -> list[Unit]:
    f, known = ctx.facts, ctx.visibility.known_types
    room = ctx.visibility.room
    out = []
    for obj in handled(f):
        for verb in CHANGES:
            c = changed(f, verb, obj, known)
            if c is None:
                continue
            q = STATE.text(verb=verb, object=object_words(obj, known))
            a = "no" if c is False else "yes"
            qa = ctx.qa(q, a, high_idx=-1 if c is False else c)
            out.append(Unit((room, q), a, (qa,)))
    if not any(u.answer == "yes" for u in out):
        raise NoQuestion("no heat, cool, clean or slice step")
    return out


def check_state(r: dict[str, Any], c: CheckContext) -> str | None:
    p = STATE.parse(r["question"])
    if p is None:
        return "question is not 'did you <verb> the <object>?'"
    known = c.visibility.known_types
    objs = [o for o in handled(c.facts) if object_words(o, known) == p["object"]]
    if len(objs) != 1:
        return "the object is not one the robot picked up"
    got = changed(c.facts, p["verb"], objs[0], known)
    if got is None:
        return "whether the object changed is not sure"
    want = "no" if got is False else "yes"
    if r["answer"] == want and r["high_idx"] != (-1 if got is False else got):
        return "high_idx is not the step that changed the object"
    return None if r["answer"] == want else f"answer should be {want!r}"


class TakenOut(NamedTuple):
    """What came out of the containers of one type in an episode."""

    opened: frozenset[str]  # the instances of it opened
    objects: frozenset[str]  # every object picked up from one of them, opened where the robot stood
    types: frozenset[str]  # the types of those the replay saw come out (out of view, then in view)
    steps: frozenset[int]  # the plan steps of those pickups


def taken_out(episode, detail) -> dict[str, TakenOut]:
    """container type -> :class:`TakenOut`. An object came out of a container when the robot
    picked it up while that container, opened where the robot stood, was still open (ALFRED's
    expert opens a container to take out or put in, and picks up only what it sees); the replay
    saw it come out when it was out of view in the state the container was opened from and in
    view when it was picked up."""
    opened: dict[str, int] = {}  # open container id -> the state it was opened from
    acc: dict[str, tuple[set[str], set[str], set[str], set[int]]] = {}
    last = -1
    for a in episode.low_actions:
        moved = a.idx - last > 1  # the QA view of an episode drops navigation actions
        last = a.idx
        if moved:
            opened = {}  # a container left behind: what is picked up next is not from it
        if a.action == "OpenObject" and a.object_id:
            opened[a.object_id] = a.idx
            acc.setdefault(object_type(a.object_id), (set(), set(), set(), set()))[0].add(a.object_id)
        elif a.action == "CloseObject" and a.object_id:
            opened.pop(a.object_id, None)
        elif a.action == "PickupObject" and a.object_id and opened:
            cid, k = max(opened.items(), key=lambda kv: kv[1])  # the last one opened is where it was
            got = acc[object_type(cid)]
            got[1].add(a.object_id)
            if a.object_id not in detail.visible[k] and a.object_id in detail.visible[a.idx]:
                got[2].add(object_type(a.object_id))
                got[3].add(a.high_idx)
    return {t: TakenOut(*map(frozenset, v)) for t, v in acc.items()}


def _one_answer(got: TakenOut) -> str | None:
    """The one type that came out of the containers of a type, where the question has one right
    answer: one instance opened, one object out of it, and the replay saw it come out."""
    if len(got.opened) == 1 and len(got.objects) == 1 and len(got.types) == 1:
        (t,) = got.types
        return t
    return None


def take_out_units(ctx: Context) -> list[Unit]:
    room = ctx.visibility.room
    out = []
    found = taken_out(ctx.facts.episode, ctx.extra["detail"])
    for ctype, got in sorted(found.items()):
        t = _one_answer(got)
        if t is not None:
            q = TAKE.text(container=words_of_type(ctype))
            qa = ctx.qa(q, with_article(words_of_type(t)), (), (t,), min(got.steps))
            out.append(Unit((room, q), qa.answer, (qa,)))
    if not out:
        raise NoQuestion("nothing surely taken out of a container opened once, or more than one object")
    return out


def check_take_out(r: dict[str, Any], c: CheckContext) -> str | None:
    p = TAKE.parse(r["question"])
    if p is None:
        return "question is not 'what did you take out of the <container>?'"
    out_of = taken_out(c.facts.episode, c.detail)
    hits = [v for ct, v in out_of.items() if words_of_type(ct) == p["container"]]
    if len(hits) == 1 and len(hits[0].objects) > 1:
        return (f"{len(hits[0].objects)} objects came out of the {p['container']}: "
                f"{', '.join(sorted(hits[0].objects))}; the question has no one answer")
    t = _one_answer(hits[0]) if len(hits) == 1 else None
    if t is None:
        return "not one container instance with one object surely taken out of it"
    if list(r["objects"]) != [t] or r["high_idx"] != min(hits[0].steps):
        return "objects or high_idx are not the type taken out and the step it was taken in"
    want = with_article(words_of_type(t))
    return None if r["answer"] == want else f"answer should be {want!r}"


def evidence_state(q: QA, c: EvidenceContext) -> tuple[int, ...]:
    """For a "yes", the states of the step that changed the object; a "no" is a sure absence."""
    return c.states.step_states(q.high_idx) if q.answer == "yes" else ()


def evidence_take_out(q: QA, c: EvidenceContext) -> tuple[int, ...]:
    """The states of the pickup's step where the type taken out is in view."""
    seen = set(c.states.seen_at.get(q.objects[0], ()))
    return tuple(k for k in c.states.step_states(q.high_idx) if k in seen)


OBJECT_STATE = ExtendedType(
    QType(QTypeSpec("object_state_yes_no", "action", "yes_no", step="some", most=OWN_CAP,
                    evidence="named_step"),
          flat(state_units),
          check_state, evidence=evidence_state),
    state_units, ("yes", "no"), (STATE,))
TAKE_OUT = ExtendedType(
    QType(QTypeSpec("take_out", "action", "object", objects=1, step="always", most=OWN_CAP,
                    evidence="seen_in_step"),
          flat(take_out_units), check_take_out, evidence=evidence_take_out),
    take_out_units, None, (TAKE,))
RECORDS = (OBJECT_STATE, TAKE_OUT)
