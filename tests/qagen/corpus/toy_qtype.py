"""A question type that does not ship: everything a new type is, in one module and one record
(docs/extending.md walks through it).

"did you open the <type>?": yes for a type the episode's low-level actions opened (an
``OpenObject`` on one of its instances), no for a type of the scene that opens and that no action
opened (the actions are the whole record of what the robot did: a sure absence). The tests
register :data:`RECORD` (``qagen.corpus.qtypes.registered``) and take it through build, validate,
audit, stats, the card, ``prompts --rule`` and ``score``. Its name is written once, in its record;
its question's words once, in :data:`QUESTION`.
"""

from __future__ import annotations

from qagen.corpus.qtypes import QType
from qagen.corpus.questions import QA, NoQuestion
from qagen.corpus.questions.actions import evidence_named_step
from qagen.evaluate import readers
from qagen.plumbing.qtypes import OWN_CAP, QTypeSpec
from qagen.plumbing.templates import Template
from qagen.plumbing.text import object_type, words_of_type

QUESTION = Template("did you open the {thing}?")  # ``thing``: the type's words ("fridge")
PREFIX = "did you open the "  # what the tests look for in a card's example row
# The types a "no" may name: those of AI2-THOR's that have a door or a lid (a "no" about an apple
# would tell its answer by its words alone).
OPENABLE = ("Box", "Cabinet", "Drawer", "Fridge", "Laptop", "Microwave", "Safe", "Toilet")


def opened(episode) -> dict[str, int]:
    """type → the plan step (high_idx) of the first low-level action that opened one of it."""
    out: dict[str, int] = {}
    for a in episode.low_actions:
        if a.action == "OpenObject" and a.object_id:
            out.setdefault(object_type(a.object_id), a.high_idx)
    return out


def open_yes_no(ctx) -> list[QA]:
    did = opened(ctx.facts.episode)
    if not did:
        raise NoQuestion("nothing opened")
    if ctx.max_per_type < 2:
        raise NoQuestion("cap below one pair")
    shut = [t for t in OPENABLE if t in ctx.visibility.scene and t not in did]
    if not shut:
        raise NoQuestion("no type of the scene that opens left shut")
    n = min(len(did), len(shut), ctx.max_per_type // 2)
    yes = sorted(did)
    pick_yes = sorted(ctx.rng.permutation(len(yes))[:n].tolist())
    pick_no = sorted(ctx.rng.permutation(len(shut))[:n].tolist())
    return [*(ctx.qa(QUESTION.text(thing=words_of_type(yes[i])), "yes", (), (yes[i],), did[yes[i]])
              for i in pick_yes),
            *(ctx.qa(QUESTION.text(thing=words_of_type(shut[i])), "no", (), (shut[i],)) for i in pick_no)]


def check_open_yes_no(r, c) -> str | None:
    slots = QUESTION.parse(r["question"])
    if slots is None or len(r["objects"]) != 1 or slots["thing"] != words_of_type(r["objects"][0]):
        return "not a question of this type about its object"
    did = opened(c.facts.episode)
    (t,) = r["objects"]
    want = "yes" if t in did else "no"
    if r["answer"] != want:
        return f"answer should be {want!r}: the episode's actions {'opened' if t in did else 'never open'} it"
    if r["high_idx"] != did.get(t, -1):
        return "high_idx is not the step that first opened it"
    return None


def read_opened(record, steps) -> str:
    """The reference reader's rule: "yes" when a step of the episode text opens the type named
    (its action "open <words>"; blind, no step: "no")."""
    slots = QUESTION.parse(record["question"])
    return "yes" if slots and any(a == f"open {slots['thing']}" for s in steps for a in s.actions) else "no"


if "opened" not in readers.RULES:
    readers.add_rule("opened", read_opened)

RECORD = QType(
    QTypeSpec("opened_yes_no", "action", "yes_no", objects=1, step="some", most=OWN_CAP,
              evidence="named_step", reader="opened"),
    open_yes_no, check_open_yes_no, None, evidence_named_step,
)
