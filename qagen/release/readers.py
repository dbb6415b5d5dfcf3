"""Reference readers of ``qagen prompts`` records: the rule that looks the answer up in the episode
text, and the same rule given only the question (``blind``: what a reader knowing no episode gets).

The rule reads what a model may read: the record's ``qtype``, ``question``, ``choices`` and
``episode`` text (:meth:`qagen.release.prompts.EpisodeView.text`, made from the episodes config),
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

Given a blind record (no episode) the same rule sees no step: every yes/no is "no", an either/or
its first option, the rest empty — chance, the floor to read the ceiling against.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from qagen.plumbing.text import IN_RECEPTACLES

_OBJ_YN = re.compile(r"^was there an? (.+)\?$")
_OBJ_EO = re.compile(r"^was there an? (.+) or an? (.+)\?$")
_DID = re.compile(r"^did you (.+)\?$")
_TEMPORAL = re.compile(r"^what did you do just (before|after) you (.+)\?$")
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


def answer(record: dict[str, Any]) -> str:
    """The rule's answer to one ``qagen prompts`` record."""
    q, qtype, text = record["question"], record["qtype"], record.get("episode")
    choices = list(record.get("choices") or ())
    if qtype.startswith("ood"):
        return "no"
    steps = parse_episode(text or "")  # blind: no step, nothing seen, nothing done
    seen = {w for s in steps for w in s.saw}
    if qtype == "object_yes_no":
        m = _OBJ_YN.match(q)
        return "yes" if m and m.group(1) in seen else "no"
    if qtype == "object_either_or":
        m = _OBJ_EO.match(q)
        opts = choices or ([m.group(1), m.group(2)] if m else [])
        hits = [o for o in opts if o in seen]
        return (hits or opts or [""])[0]
    phrases = plan_phrases(steps)
    if qtype == "simple_action_yes_no":
        m = _DID.match(q)
        return "yes" if m and m.group(1) in _done(steps) else "no"
    if qtype == "simple_action_either_or":
        done = _done(steps)
        hits = [o for o in choices if o in done]
        return (hits or choices or [""])[0]
    if qtype == "complex_action_yes_no":
        m = _DID.match(q)
        return "yes" if m and _closest(m.group(1), phrases)[1] >= 0.5 else "no"
    m = _TEMPORAL.match(q)
    if m:
        when, what = m.groups()
        if qtype.startswith("simple"):
            i = phrases.index(what) if what in phrases else -1
        else:
            i = _closest(what, phrases)[0]
        j = i - 1 if when == "before" else i + 1
        return phrases[j] if i >= 0 and 0 <= j < len(phrases) else ""
    if qtype == "long_summary":
        return ", ".join(phrases)
    if qtype == "short_summary":
        acts = [p for p in phrases if not p.startswith("go to ")]
        return acts[-1] if acts else ""
    return ""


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


__all__ = ["Step", "answer", "parse_episode", "plan_phrases", "prediction", "read", "step_phrase"]
