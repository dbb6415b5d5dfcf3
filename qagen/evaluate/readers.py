"""Reference readers of ``qagen prompts`` records: the rule that looks the answer up in the episode
text, and the same rule given only the question (``blind``: what a reader knowing no episode gets).

The rule reads what a model may read: the record's ``qtype``, ``question``, ``choices`` and
``episode`` text (:meth:`qagen.evaluate.prompts.EpisodeView.text`, made from the episodes config),
nothing else of the release (no annotation: ``objects``, ``high_idx``, evidence) or the replay:

- object questions: "yes" when the type was seen at some step (either/or: the option seen);
  the episode text lists every surely-seen type, so this is the ceiling perfect perception gives;
- action and temporal questions: each plan step is rebuilt as the corpus words it ("pick up the
  cloth", "put the cloth in the bathtub basin", "heat the potato", ...) from its actions; a
  step that only walks is "go to the <receptacle it faced next>", a guess (the text never says
  where a walk went). A simple question is matched exactly against the rebuilt steps, a complex one
  (a human sentence) to the step sharing most words with it;
- summaries: the long summary is the rebuilt steps joined; the short one the last step that is not
  a walk; out-of-distribution questions: "no".

Each type's record names its rule (:attr:`~qagen.plumbing.qtypes.QTypeSpec.reader`, one of
:data:`RULES`); a record of a type the reader has no rule for is an error, never an answer "".

Given a blind record (no episode) the same rule sees no step: every yes/no is "no", an either/or
its first option, the rest empty — chance, the floor to read the ceiling against.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from qagen.corpus.questions import objects
from qagen.corpus.questions.actions import DID
from qagen.corpus.questions.temporal import QUESTION as WHEN
from qagen.plumbing.errors import DataError
from qagen.plumbing.qtypes import SPECS
from qagen.plumbing.text import IN_RECEPTACLES

_ARTICLE = re.compile(r"^an? (.+)$")
_STEP = re.compile(r"^step (\d+): (.*?)(?:; saw (.*))?$")
_WORD = re.compile(r"[a-z0-9]+")
_STOP = frozenset("the a an to of and then on in into from with at your you it its".split())


@dataclass(frozen=True)
class Step:
    actions: tuple[str, ...]
    saw: tuple[str, ...]


def parse_episode(text: str) -> list[Step]:
    """The steps of an episode text, in order."""
    steps = []
    for line in text.splitlines():
        m = _STEP.match(line.strip())
        if m:
            acts = tuple(a.strip() for a in m.group(2).split(",") if a.strip() and a.strip() != "stop")
            saw = tuple(w.strip() for w in (m.group(3) or "").split(",") if w.strip())
            steps.append(Step(acts, saw))
    return steps


def _plain(words: str) -> str:
    """Type words as a plan names the object: a slice is the thing sliced ("sliced apple" → "apple")."""
    for state in ("sliced ", "cracked "):
        if words.startswith(state):
            return words[len(state):]
    return words


def _put(obj: str, rec: str) -> str:
    prep = "in" if rec.replace(" ", "") in IN_RECEPTACLES else "on"
    return f"put the {_plain(obj)} {prep} the {rec}"


def _is_walk(step: Step) -> bool:
    return all(a.startswith("walk") for a in step.actions)


def _targets(step: Step) -> list[str]:
    """The types a step acts on, in order, receptacles after their object."""
    out = []
    for a in step.actions:
        if a.startswith("walk"):
            continue
        verb_obj = a.split(" into ")
        for v in ("pick up ", "put ", "open ", "close ", "turn on ", "turn off ", "slice "):
            if verb_obj[0].startswith(v):
                out.append(verb_obj[0][len(v):])
        out += verb_obj[1:]
    return out


def step_phrase(step: Step, following: Step | None) -> str:
    """A step as the corpus's plan text words it (a walk: a guess at where it went)."""
    acts = step.actions
    if _is_walk(step):
        if following is not None:
            puts = [a.split(" into ")[1] for a in following.actions if " into " in a]
            if puts:
                return f"go to the {puts[0]}"
            tg = _targets(following)
            if tg:
                first = following.actions[0] if following.actions else ""
                return f"go to the {tg[0]}" if not first.startswith("pick up ") else \
                    f"go to the {_receptacle_guess(step, following, tg[0])}"
        return "go to the " + (step.saw[-1] if step.saw else "room")
    puts = [a for a in acts if a.startswith("put ") and " into " in a]
    on = [a[len("turn on "):] for a in acts if a.startswith("turn on ")]
    picks = [a[len("pick up "):] for a in acts if a.startswith("pick up ")]
    slices = [a[len("slice "):] for a in acts if a.startswith("slice ")]
    put_in = {a[len("put "):].split(" into ")[1]: a[len("put "):].split(" into ")[0] for a in puts}
    if "microwave" in on and "microwave" in put_in:
        return f"heat the {_plain(put_in['microwave'])}"
    if "fridge" in put_in and picks:
        return f"cool the {_plain(put_in['fridge'])}"
    if "faucet" in on and "sink basin" in put_in:
        return f"clean the {_plain(put_in['sink basin'])}"
    if slices:
        return f"slice the {_plain(slices[0])}"
    if puts:
        obj, rec = puts[0][len("put "):].split(" into ")
        return _put(obj, rec)
    if picks:
        return f"pick up the {_plain(picks[0])}"
    if on:
        return f"toggle the {on[0]}"
    return acts[0] if acts else ""


# Where things are picked up from: a walk before a pickup went to one of these (first seen wins).
_SURFACES = ("countertop", "dining table", "side table", "coffee table", "desk", "dresser", "shelf",
             "bed", "sofa", "armchair", "tv stand", "cabinet", "drawer", "fridge", "sink basin",
             "bathtub basin", "toilet", "garbage can", "stove burner", "microwave", "ottoman", "safe",
             "cart", "toilet paper hanger", "hand towel holder", "towel holder", "laundry hamper")


def _receptacle_guess(walk: Step, following: Step, obj: str) -> str:
    """Where the object picked up next was: a surface seen both walking and at the pickup."""
    both = [w for w in following.saw if w in walk.saw and w in _SURFACES]
    if both:
        return min(both, key=_SURFACES.index)
    any_s = [w for w in following.saw if w in _SURFACES]
    return any_s[0] if any_s else obj


def plan_phrases(steps: list[Step]) -> list[str]:
    out = [step_phrase(s, steps[i + 1] if i + 1 < len(steps) else None) for i, s in enumerate(steps)]
    return [p for p in out if p]


def _done(steps: list[Step]) -> set[str]:
    """Every action the episode shows as done, as the corpus words it (the low actions too)."""
    done = set(plan_phrases(steps))
    for s in steps:
        for a in s.actions:
            if a.startswith("pick up "):
                done.add(f"pick up the {_plain(a[len('pick up '):])}")
            elif a.startswith("put ") and " into " in a:
                done.add(_put(*a[len("put "):].split(" into ")))
            elif a.startswith("turn on "):
                done.add(f"toggle the {a[len('turn on '):]}")
            elif a.startswith("slice "):
                done.add(f"slice the {_plain(a[len('slice '):])}")
    return done


def _words(text: str) -> set[str]:
    return {w for w in _WORD.findall(text.lower()) if w not in _STOP}


def _closest(sentence: str, phrases: Iterable[str]) -> tuple[int, float]:
    """Index of the phrase sharing most words with ``sentence`` (Jaccard), and that share."""
    ws, best = _words(sentence), (-1, 0.0)
    for i, p in enumerate(phrases):
        wp = _words(p)
        j = len(ws & wp) / len(ws | wp) if ws | wp else 0.0
        if j > best[1]:
            best = (i, j)
    return best


# A rule: the answer to a record's question given the episode's steps (none for a blind record).
Rule = Callable[[dict[str, Any], list[Step]], str]


def _first(options: list[str], hits: list[str]) -> str:
    return (hits or options or [""])[0]


def _type_words(thing: str) -> str | None:
    """"a mug" → "mug": the type's words of a question's object (None without an article)."""
    m = _ARTICLE.match(thing)
    return m.group(1) if m else None


def _seen(r: dict[str, Any], steps: list[Step]) -> str:
    m = objects.THERE.parse(r["question"])
    words = _type_words(m["thing"]) if m else None
    return "yes" if words and words in {w for s in steps for w in s.saw} else "no"


def _seen_option(r: dict[str, Any], steps: list[Step]) -> str:
    m = objects.EITHER.parse(r["question"])
    parsed = [_type_words(m["a"]), _type_words(m["b"])] if m else []
    opts = list(r.get("choices") or ()) or ([str(w) for w in parsed] if parsed and None not in parsed else [])
    seen = {w for s in steps for w in s.saw}
    return _first(opts, [o for o in opts if o in seen])


def _done_yes_no(r: dict[str, Any], steps: list[Step]) -> str:
    m = DID.parse(r["question"])
    return "yes" if m and m["step"] in _done(steps) else "no"


def _done_option(r: dict[str, Any], steps: list[Step]) -> str:
    opts, done = list(r.get("choices") or ()), _done(steps)
    return _first(opts, [o for o in opts if o in done])


def _done_in_words(r: dict[str, Any], steps: list[Step]) -> str:
    m = DID.parse(r["question"])
    return "yes" if m and _closest(m["step"], plan_phrases(steps))[1] >= 0.5 else "no"


def _next_step(in_words: bool) -> Rule:
    def rule(r: dict[str, Any], steps: list[Step]) -> str:
        m = WHEN.parse(r["question"])
        if m is None:
            return ""
        when, what = m["when"], m["step"]
        phrases = plan_phrases(steps)
        if in_words:
            i = _closest(what, phrases)[0]
        else:
            i = phrases.index(what) if what in phrases else -1
        j = i - 1 if when == "before" else i + 1
        return phrases[j] if i >= 0 and 0 <= j < len(phrases) else ""
    return rule


def _narrate(r: dict[str, Any], steps: list[Step]) -> str:
    return ", ".join(plan_phrases(steps))


def _last_act(r: dict[str, Any], steps: list[Step]) -> str:
    acts = [p for p in plan_phrases(steps) if not p.startswith("go to ")]
    return acts[-1] if acts else ""


# The rules a type's record may name (:attr:`qagen.plumbing.qtypes.QTypeSpec.reader`); a new
# type's module adds its own with :func:`add_rule`.
RULES: dict[str, Rule] = {
    "no": lambda r, steps: "no",
    "seen": _seen, "seen_option": _seen_option,
    "done": _done_yes_no, "done_option": _done_option, "done_in_words": _done_in_words,
    "next_step": _next_step(False), "next_step_in_words": _next_step(True),
    "narrate": _narrate, "last_act": _last_act,
}


def add_rule(name: str, rule: Rule) -> None:
    """Make ``rule`` one a type's record may name as its reader. A name already taken is an error."""
    if name in RULES:
        raise ValueError(f"reader rule {name!r} already exists")
    RULES[name] = rule


def rule_of(qtype: str) -> Rule:
    """The rule ``qtype``'s record names; a type without a record, or whose record names no rule
    the reader has, is an error in one line (the reader never answers "" for a type it does not know)."""
    s = SPECS.get(qtype)
    if s is None:
        raise DataError(f"the reference reader meets question type {qtype!r}, which has no record "
                        f"(known: {', '.join(SPECS)})")
    if not s.reader:
        raise DataError(f"question type {qtype!r} has no reader rule: the reference reader cannot answer it "
                        "(answer with a model, --model)")
    if s.reader not in RULES:
        raise DataError(f"question type {qtype!r}: its record names reader rule {s.reader!r}, which the "
                        f"reference reader has not (rules: {', '.join(RULES)})")
    return RULES[s.reader]


def answer(record: dict[str, Any]) -> str:
    """The rule's answer to one ``qagen prompts`` record (the rule its type's record names)."""
    rule = rule_of(record["qtype"])
    return rule(record, parse_episode(record.get("episode") or ""))  # blind: no step, nothing seen


def prediction(record: dict[str, Any], text: str) -> dict[str, Any]:
    """A prediction for ``qagen score`` answering one prompts record with ``text``: its id, and
    what lets the scorer refuse it against another release (the record's question and release
    fingerprint), and the column of an ood question."""
    p = {"question_id": record["question_id"], "prediction": text}
    for key in ("question", "release", "column"):
        if record.get(key):
            p[key] = record[key]
    return p


def read(records: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rule's predictions of ``records`` (:func:`prediction`)."""
    return [prediction(r, answer(r)) for r in records]


__all__ = ["RULES", "Rule", "Step", "add_rule", "answer", "parse_episode", "plan_phrases", "prediction",
           "read", "rule_of", "step_phrase"]
