"""What every question type works from: the facts of one episode, the record it emits, a registry.

:class:`EpisodeFacts` is derived from an :class:`~qagen.sources.episode.Episode` alone (plan steps in
simple English, what was actually done at the low level, usable annotations). The generator
samples from it; ``validate`` re-derives answers from it without any of the sampling code.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from typing import Any, Literal, NamedTuple

import numpy as np

from qagen.corpus.visibility import EpisodeStates, Visibility
from qagen.plumbing.qtypes import QTypeSpec, spec
from qagen.plumbing.text import VERBS, clean_sentence, long_summary, object_type, step_text, usable_sentence
from qagen.sources.episode import Episode, EpisodeError

_ARITY = {v: 1 for v in VERBS} | {"PutObject": 2}
# State suffixes a manipulated object's type carries after a state change (AppleSliced).
_SUFFIXES = ("Sliced", "Cracked")


class Step(NamedTuple):
    high_idx: int  # index in plan.high_pddl
    verb: str
    args: tuple[str, ...]  # lower-case types, empty arguments filled in (see EpisodeFacts)
    text: str  # "put the apple in the fridge"


@dataclass(frozen=True)
class EpisodeFacts:
    episode: Episode
    steps: tuple[Step, ...]
    text_count: dict[str, int]  # converted step text → occurrences in the plan
    done: frozenset[str]  # every step text the episode did: plan steps + low-level interactions
    # annotation index → cleaned step sentences, only annotations as long as the plan
    aligned: dict[int, tuple[str, ...]]
    summaries: tuple[tuple[int, str], ...]  # (annotation index, cleaned task_desc), first of each text
    long_summary: str

    @property
    def episode_id(self) -> str:
        return self.episode.episode_id

    @property
    def sentences(self) -> frozenset[str]:
        return frozenset(s for sents in self.aligned.values() for s in sents)

    def unique_step(self, j: int) -> bool:
        return self.text_count[self.steps[j].text] == 1

    @cached_property
    def named_steps(self) -> dict[str, set[int]]:
        return self.sentence_steps()

    def sentence_steps(self) -> dict[str, set[int]]:
        """Cleaned sentence → the step positions it describes across aligned annotations."""
        out: dict[str, set[int]] = {}
        for sents in self.aligned.values():
            for j, s in enumerate(sents):
                out.setdefault(s, set()).add(j)
        return out


@lru_cache(maxsize=65536)
def _type_lower(object_id: str) -> tuple[str, ...]:
    t = object_type(object_id)
    names = [t.lower()]
    for suf in _SUFFIXES:
        if t.endswith(suf) and len(t) > len(suf):
            names.append(t[: -len(suf)].lower())  # "apple" for "AppleSliced": plans name it so
    return tuple(names)


def episode_facts(ep: Episode, known_types: tuple[str, ...] = ()) -> EpisodeFacts:
    """Derive the facts; raise EpisodeError for a plan the questions cannot describe."""
    src = ep.source or ep.task_path
    steps: list[Step] = []
    held: str | None = None
    for h in ep.steps:
        base = f"plan.high_pddl[{h.high_idx}].discrete_action"
        if h.action not in _ARITY:
            raise EpisodeError(src, f"{base}.action", f"unknown plan action {h.action!r}")
        args = list(h.args)
        if len(args) != _ARITY[h.action]:
            raise EpisodeError(src, f"{base}.args",
                               f"{h.action} needs {_ARITY[h.action]} argument(s), got {args}")
        if args[0] == "" and h.action in ("CoolObject", "HeatObject", "CleanObject") and held:
            # ALFRED leaves the object of a few state changes empty; it is the one in hand.
            args[0] = held
        if any(not a for a in args):
            raise EpisodeError(src, f"{base}.args", "empty argument")
        if h.action == "PickupObject":
            held = args[0]
        elif h.action == "PutObject":
            held = None
        steps.append(Step(h.high_idx, h.action, tuple(args), step_text(h.action, args, known_types)))
    if not steps:
        raise EpisodeError(src, "plan.high_pddl", "no action steps")
    counts = Counter(s.text for s in steps)

    done = set(counts)
    held_id: str | None = None
    for a in ep.low_actions:
        # What the low-level actions did counts as done too: a HeatObject step puts the object
        # in the microwave, so "did you put the apple in the microwave?" must never be a "no".
        if a.action == "PickupObject" and a.object_id:
            held_id = a.object_id
            done.update(step_text("PickupObject", [n], known_types) for n in _type_lower(a.object_id))
        elif a.action == "PutObject" and a.receptacle_object_id:
            obj = a.object_id or held_id
            if obj:
                for o in _type_lower(obj):
                    for r in _type_lower(a.receptacle_object_id):
                        done.add(step_text("PutObject", [o, r], known_types))
            held_id = None
        elif a.action == "ToggleObjectOn" and a.object_id:
            done.update(step_text("ToggleObject", [n], known_types) for n in _type_lower(a.object_id))
        elif a.action == "SliceObject" and a.object_id:
            done.update(step_text("SliceObject", [n], known_types) for n in _type_lower(a.object_id))

    aligned: dict[int, tuple[str, ...]] = {}
    summaries: list[tuple[int, str]] = []
    seen_desc: set[str] = set()
    for i, ann in enumerate(ep.annotations):
        desc = clean_sentence(ann.task_desc)
        if usable_sentence(desc) and desc not in seen_desc:
            seen_desc.add(desc)
            summaries.append((i, desc))
        if len(ann.high_descs) == len(steps):
            sents = tuple(clean_sentence(s) for s in ann.high_descs)
            # A sentence broken over lines is two annotations run together: not one step's words.
            if all(usable_sentence(s) for s in sents):
                aligned[i] = sents
    return EpisodeFacts(
        episode=ep,
        steps=tuple(steps),
        text_count=dict(counts),
        done=frozenset(done),
        aligned=aligned,
        summaries=tuple(summaries),
        long_summary=long_summary([s.text for s in steps]),
    )


class QA(NamedTuple):
    """One question before the episode's columns and its id are filled in (a named tuple: a
    build makes half a million of them, and its fields are the row's columns in order)."""

    qtype: str
    question: str
    answer: str
    choices: tuple[str, ...] = ()
    objects: tuple[str, ...] = ()
    high_idx: int = -1
    annotation_idx: int = -1


@dataclass
class Context:
    facts: EpisodeFacts
    visibility: Visibility
    rng: np.random.Generator
    max_per_type: int  # the cap of the type drawing (QType.cap: the run's, or the type's own)
    priors: Any  # qagen.corpus.priors.Priors
    pool: Any = None  # qagen.corpus.questions.actions.SentencePool of the episode's split
    extra: dict[str, Any] = field(default_factory=dict)
    qtype: str = ""  # the type drawing (its record's name, set by the generator's caller)

    def qa(self, question: str, answer: str, choices: tuple[str, ...] = (), objects: tuple[str, ...] = (),
           high_idx: int = -1, annotation_idx: int = -1) -> QA:
        """A question of the type drawing: a generator never writes its own type's name."""
        return QA(self.qtype, question, answer, choices, objects, high_idx, annotation_idx)


Generator = Callable[[Context], list[QA]]


class NoQuestion(Exception):  # noqa: N818 (a result, not an error)
    """A generator's word that it has nothing to ask of this episode, and why (the manifest
    counts episodes per qtype and reason, as CLEVR's generator reports its rejections)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class CheckContext:
    """What an answer check (``qagen validate --replay``) reads besides the row: the episode's
    facts and visibility, the release's priors, and per sentence of the split the episodes
    that wrote it and the step texts it describes."""

    facts: EpisodeFacts
    visibility: Visibility
    priors: Any
    sentences: dict[str, tuple[set[str], set[str]]]
    # the episode's replay state by state (qagen.corpus.extended.detail.EpisodeDetail), for the
    # checks of the types that read it; None where no row of the split needs it
    detail: Any = None


Check = Callable[[dict[str, Any], CheckContext], "str | None"]


@dataclass(frozen=True)
class EvidenceContext:
    """What a question's evidence is read from: the episode's facts and its replay states."""

    facts: EpisodeFacts
    states: EpisodeStates


# A question's evidence: the states (``state_idx``, ascending) that support its answer, from the
# question's own record and the replay; () where the answer is a sure absence.
Evidence = Callable[[QA, EvidenceContext], tuple[int, ...]]


def qa_of_row(r: dict[str, Any]) -> QA:
    """The :class:`QA` a shard row was made from (its question columns)."""
    return QA(r["qtype"], r["question"], r["answer"], tuple(r["choices"]), tuple(r["objects"]), r["high_idx"],
              r["annotation_idx"])


# -- a type's record: its release facts, generator, check, evidence and prior fit -------------


class PriorFit(NamedTuple):
    """How :func:`qagen.corpus.prior_fit.fit_priors` weights a type's positives: ``weights`` "object"
    (per object type) or "step" (per plan step text), fitted for ``cap // per`` positives per
    episode (``cap``: :meth:`QType.cap` of the type that owns the fit; for objects, at most
    ``negatives(n, n_in)`` of an episode's n candidate negatives, n_in of them of its scene), so
    that each type/step is a "yes" (or the answer) as often as not. The generator draws with the
    same limits."""

    weights: Literal["object", "step"]
    per: int
    negatives: Callable[[Any], Any] | None = None


@dataclass(frozen=True)
class QType:
    spec: QTypeSpec
    generate: Generator
    check: Check
    prior: PriorFit | None = None  # None: positives drawn unweighted (or by another type's fit)
    # The states that support an answer (``evidence_states``): generated with the row, and
    # checked against the episode rows by ``validate`` and against the replay by ``validate
    # --replay``. Every type of the default config has one (a config without episode rows, as the
    # extended one, writes no evidence).
    evidence: Evidence | None = None

    @property
    def name(self) -> str:
        return self.spec.name

    def evidence_states(self, q, ev) -> tuple[int, ...]:
        """``q``'s evidence by the type's rule; a type without one cannot go into a build whose
        rows carry evidence."""
        if self.evidence is None:
            raise ValueError(f"question type {self.name}: no evidence rule (QType.evidence), which every "
                             "type of a build with episode rows needs")
        return self.evidence(q, ev)

    @property
    def category(self) -> str:
        return self.spec.category

    @property
    def answers(self) -> str:
        return self.spec.answers

    @property
    def most(self) -> int | None:
        return self.spec.most

    def cap(self, max_per_type: int) -> int:
        """How many questions of this type an episode may ask in a run of ``max_per_type``."""
        return self.spec.cap(max_per_type)


def attach(generate: Generator, check: Check, evidence: Evidence, prior: PriorFit | None = None) -> QType:
    """A shipped type's record: the generator's name is the type's, whose release facts are its
    record in :mod:`qagen.plumbing.qtypes` (a name without one is an error)."""
    return QType(spec(generate.__name__), generate, check, prior, evidence)



# -- sampling helpers shared by the families ---------------------------------------------


def weighted_order(rng: np.random.Generator, items: list, weights: list[float] | np.ndarray) -> list:
    """All ``items`` in a random order where heavier items tend to come first (Efraimidis–Spirakis)."""
    n = len(items)
    if n <= 1:
        if n:
            rng.random()  # the same draw as rng.random(1): one item still uses up one number
        return list(items)
    w = np.maximum(np.asarray(weights, dtype=float), 1e-300)
    # Ascending -log(u) / w is descending u ** (1 / w), the textbook key, without its underflow
    # to 0 for tiny weights (which tied them and let list order decide among them).
    keys = -np.log(rng.random(n))
    keys /= w
    return [items[i] for i in keys.argsort(kind="stable").tolist()]  # ints index a list fastest


def capped_pps(w: np.ndarray, k: float) -> np.ndarray:
    """Inclusion probabilities of k of n items, proportional to ``w`` and capped at 1:
    pi_i = min(1, c * w_i) with sum(pi) = k (all ones when k >= n). What the priors fit assumes of
    each draw (``qagen.corpus.prior_fit._inclusion``), computed here for one draw to its fixed point."""
    n = len(w)
    if k >= n:
        return np.ones(n)
    pi = w * (k / w.sum())
    capped = np.zeros(n, dtype=bool)
    while True:  # cap the items at 1 and spread what they lose over the others
        over = ~capped & (pi >= 1.0)
        if not over.any():
            return pi
        capped |= over
        free = w[~capped].sum()
        pi = np.where(capped, 1.0, w * ((k - capped.sum()) / free if free > 0 else 0.0))


def pps_sample(rng: np.random.Generator, items: list, weights, k: int) -> list:
    """k of ``items``, each drawn with exactly its :func:`capped_pps` probability: systematic
    sampling over a random order of the items (one uniform for all k), returned in that order.
    A sequential weighted draw (:func:`weighted_order`) includes heavy items less often than
    their weight says, so fitted weights would miss the counts they were fitted for."""
    n = len(items)
    if k <= 0 or not n:
        return []
    w = np.maximum(np.asarray(weights, dtype=float), 1e-300)
    order = rng.permutation(n)
    pi = capped_pps(w[order], min(k, n))
    cum = np.cumsum(pi)
    cum[-1] = min(k, n)  # the sum is k: no rounding may leave the last point beyond it
    picks = np.searchsorted(cum, rng.random() + np.arange(min(k, n)), side="right")
    return [items[order[i]] for i in np.minimum(picks, n - 1).tolist()]


def shuffled(rng: np.random.Generator, items: list) -> list:
    """``items`` in the order of ``rng.permutation(len(items))`` (which draws nothing for 0 or
    1 item)."""
    if len(items) <= 1:
        return list(items)
    return [items[i] for i in rng.permutation(len(items)).tolist()]


def balanced_first(rng: np.random.Generator, n: int) -> np.ndarray:
    """n booleans "correct option first", as near half True as n allows, in random order."""
    flags = np.zeros(n, dtype=bool)
    flags[: n // 2] = True
    if n % 2:
        flags[-1] = bool(rng.integers(2))
    return rng.permutation(flags)

