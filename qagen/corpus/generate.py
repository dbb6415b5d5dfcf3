"""Questions for one episode: ``generate(episode, visibility, rng, max_per_type, priors=...)``.

The same function builds the static corpus and serves trainers that draw fresh questions
every epoch. The types of :data:`qagen.corpus.qtypes.TABLE` run in table order, each drawing from its
own stream spawned from ``rng``; this base does what every type shares: it drops questions an
earlier type asked, balances yes/no, applies the type's cap (:meth:`~qagen.corpus.qtypes.QType.cap`),
and records why a type asked nothing.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from qagen.sources.episode import Episode

from .qtypes import DEFAULT_MAX_PER_TYPE, TABLE
from .questions import QA, Context, EpisodeFacts, NoQuestion, SentencePool, episode_facts
from .questions.base import EvidenceContext
from .rows import row_dict
from .visibility import EpisodeStates, Visibility

# 6.0: the release carries the extended config (qagen/corpus/extended) beside the nine types, whose
# rules and rows are 5.0's.
# 7.0: the question rows hold what a model may read and the answer; the analysis columns are the
# annotations config (qagen.plumbing.schema.COLUMN_ROLES).
GENERATOR_VERSION = "7.0"
# Reasons the base itself gives, beside the generators' own.
ALL_ASKED = "every question already asked by an earlier type"
NO_PAIR = "no yes/no pair left once repeats are dropped"
NOTHING = "no candidates"


def episode_rng(seed: int, episode_id: str) -> np.random.Generator:
    """The episode's generator, from (run seed, episode id) through sha256: stable across runs,
    machines and Python versions (never ``hash()``), independent of every other episode."""
    digest = hashlib.sha256(f"qagen:{seed}:{episode_id}".encode()).digest()
    return np.random.default_rng(np.random.SeedSequence(int.from_bytes(digest[:16], "little")))


def _first_of_permutation(rng: np.random.Generator, idx: list[int], n: int) -> list[int]:
    """The first n of ``rng.permutation(idx)``, with the same draws (none for 0 or 1 item)."""
    if len(idx) <= 1:
        return idx[:n]
    p = rng.permutation(len(idx))
    return idx if n == len(idx) else [idx[j] for j in p[:n].tolist()]


def _balance(rng: np.random.Generator, qas: list) -> list:
    """Equal yes and no: drop random surplus answers (only needed after de-duplication)."""
    yes = [i for i, q in enumerate(qas) if q.answer == "yes"]
    no = [i for i, q in enumerate(qas) if q.answer == "no"]
    n = min(len(yes), len(no))
    keep_yes, keep_no = _first_of_permutation(rng, yes, n), _first_of_permutation(rng, no, n)
    if len(keep_yes) + len(keep_no) == len(qas):
        return qas
    keep = set(keep_yes) | set(keep_no)
    return [q for i, q in enumerate(qas) if i in keep]


class Generated(NamedTuple):
    """An episode's questions as (k, QA) in table order, and per qtype that asked nothing, why."""

    qas: list[tuple[int, QA]]
    skipped: dict[str, str]


def generate_episode(
    episode: Episode,
    visibility: Visibility,
    rng: np.random.Generator,
    max_per_type: int = DEFAULT_MAX_PER_TYPE,
    *,
    priors: Any,
    pool: SentencePool | Mapping[int, SentencePool] | None = None,
    facts: EpisodeFacts | None = None,
    qtypes: tuple[str, ...] | None = None,
) -> Generated:
    """The questions of every type of ``qtypes`` (default: the whole table) for one episode:
    what :func:`generate` turns into rows."""
    if priors is None:
        raise ValueError("generate() needs priors: Priors.load(<release>/priors.json) or compute_priors(...)")
    if facts is None:
        facts = episode_facts(episode, visibility.known_types)
    # Negatives and weights come from the episode's room type (see qagen.corpus.priors).
    room = visibility.room
    priors = priors.room(room)
    if isinstance(pool, Mapping):
        pool = pool.get(room)
    taken: set[tuple[str, str]] = set()
    out: list[tuple[int, QA]] = []
    skipped: dict[str, str] = {}
    ctx = Context(facts, visibility, rng, max_per_type, priors, pool, {"taken": taken})  # shared by all types
    # Each type draws from its own stream (spawned in table order, whichever types are asked),
    # so a change to one type's draws leaves every other type's questions as they were.
    streams = rng.spawn(len(TABLE))
    for qt, stream in zip(TABLE.values(), streams, strict=True):
        if qtypes is not None and qt.name not in qtypes:
            continue
        ctx.rng, ctx.qtype = stream, qt.name
        ctx.max_per_type = cap = qt.cap(max_per_type)
        try:
            drawn = qt.generate(ctx)
        except NoQuestion as e:
            skipped[qt.name] = e.reason
            continue
        # Drop what an earlier type asked; of repeats, keep the first place and the last record.
        unique: dict[tuple[str, str], QA] = {}
        for q in drawn:
            key = (q.question, q.answer)
            if key not in taken:
                unique[key] = q
        qas = list(unique.values())
        if qt.answers == "yes_no":
            qas = _balance(stream, qas)
        if not qas:
            skipped[qt.name] = NOTHING if not drawn else ALL_ASKED if not unique else NO_PAIR
        for k, q in enumerate(qas[:cap]):
            taken.add((q.question, q.answer))
            out.append((k, q))
    return Generated(out, skipped)


def generate_qas(episode: Episode, visibility: Visibility, rng: np.random.Generator,
                 max_per_type: int = DEFAULT_MAX_PER_TYPE,
                 **kw: Any) -> list[tuple[int, QA]]:
    """(k, QA) per question, in table order (:func:`generate_episode` without the reasons)."""
    return generate_episode(episode, visibility, rng, max_per_type, **kw).qas


def generate(
    episode: Episode,
    visibility: Visibility,
    rng: np.random.Generator,
    max_per_type: int = DEFAULT_MAX_PER_TYPE,
    *,
    priors: Any,
    pool: SentencePool | Mapping[int, SentencePool] | None = None,
    facts: EpisodeFacts | None = None,
    qtypes: tuple[str, ...] | None = None,
    states: EpisodeStates | None = None,
) -> list[dict[str, Any]]:
    """One row dict per question (columns of :data:`qagen.plumbing.schema.QA_ARROW_SCHEMA`).

    ``priors``: :class:`qagen.corpus.priors.Priors` (a release ships its ``priors.json``); ``pool``:
    the split's sentence pools per room type (:func:`~qagen.corpus.questions.actions.room_pools` of its
    usable episodes, this one among them: complex yes/no asks the sentences its pool holds),
    without which complex yes/no has no negatives and is skipped. ``states``: the episode's replay
    states (:func:`~qagen.corpus.visibility.load_episode_states`), from which each row's
    ``evidence_states`` come (without them the rows carry none). Raises
    :class:`qagen.sources.episode.EpisodeError` for an episode that cannot be described.
    """
    qas = generate_qas(episode, visibility, rng, max_per_type, priors=priors, pool=pool, facts=facts,
                       qtypes=qtypes)
    if states is None:
        return [row_dict(episode, q, k) for k, q in qas]
    ev = EvidenceContext(facts or episode_facts(episode, visibility.known_types), states)
    return [row_dict(episode, q, k, TABLE[q.qtype].evidence_states(q, ev)) for k, q in qas]


__all__ = ["GENERATOR_VERSION", "Generated", "episode_rng", "generate", "generate_episode", "generate_qas"]
