"""Questions for one episode: ``generate(episode, visibility, rng, max_per_type, priors=...)``.

The same function builds the static corpus and serves trainers that draw fresh questions
every epoch. The qtypes draw from ``rng`` one after another in the fixed qtype order.
"""

from __future__ import annotations

import hashlib
import sys
import types
from typing import Any

import numpy as np

from .episode import Episode
from .questions import QA, REGISTRY, Context, EpisodeFacts, SentencePool, episode_facts
from .schema import CATEGORY, QUESTION_QTYPES, SUMMARY_QTYPES, YES_NO_QTYPES
from .visibility import Visibility

GENERATOR_VERSION = "1.0"
DEFAULT_QTYPES = QUESTION_QTYPES + SUMMARY_QTYPES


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


def generate_qas(
    episode: Episode,
    visibility: Visibility,
    rng: np.random.Generator,
    max_per_type: int = 10,
    *,
    priors: Any,
    pool: SentencePool | None = None,
    facts: EpisodeFacts | None = None,
    qtypes: tuple[str, ...] = DEFAULT_QTYPES,
) -> list[tuple[int, QA]]:
    """(k, QA) per question, in qtype order: what :func:`generate` turns into rows."""
    if priors is None:
        raise ValueError("generate() needs priors: Priors.load(<release>/priors.json) or compute_priors(...)")
    if facts is None:
        facts = episode_facts(episode, visibility.known_types)
    taken: set[tuple[str, str]] = set()
    shared: dict[str, Any] = {"taken": taken}
    out: list[tuple[int, QA]] = []
    ctx = Context(facts, visibility, rng, max_per_type, priors, pool, shared)  # the same for every qtype
    for qtype in DEFAULT_QTYPES:
        if qtype not in qtypes:
            continue
        # Drop what an earlier qtype asked; of repeats, keep the first place and the last record.
        unique: dict[tuple[str, str], QA] = {}
        for q in REGISTRY[qtype](ctx):
            key = (q.question, q.answer)
            if key not in taken:
                unique[key] = q
        qas = list(unique.values())
        if qtype in YES_NO_QTYPES:
            qas = _balance(rng, qas)
        for k, q in enumerate(qas[:max_per_type]):
            taken.add((q.question, q.answer))
            out.append((k, q))
    return out


def generate(
    episode: Episode,
    visibility: Visibility,
    rng: np.random.Generator,
    max_per_type: int = 10,
    *,
    priors: Any,
    pool: SentencePool | None = None,
    facts: EpisodeFacts | None = None,
    qtypes: tuple[str, ...] = DEFAULT_QTYPES,
) -> list[dict[str, Any]]:
    """One row dict per question (columns of :data:`qagen.schema.QA_ARROW_SCHEMA`).

    ``priors``: :class:`qagen.priors.Priors` (a release ships its ``priors.json``); ``pool``:
    the split's :class:`SentencePool`, without which complex yes/no has no negatives and is
    skipped. Raises :class:`qagen.episode.EpisodeError` for an episode that cannot be described.
    """
    qas = generate_qas(episode, visibility, rng, max_per_type, priors=priors, pool=pool, facts=facts,
                       qtypes=qtypes)
    return [_row(episode, q, k) for k, q in qas]


def _row(ep: Episode, q: QA, k: int) -> dict[str, Any]:
    return {
        "question_id": f"{ep.episode_id}/{q.qtype}/{k:02d}",
        "split": ep.split,
        "episode_id": ep.episode_id,
        "task_path": ep.task_path,
        "scene": ep.scene,
        "task_type": ep.task_type,
        "qtype": q.qtype,
        "category": CATEGORY[q.qtype],
        "question": q.question,
        "answer": q.answer,
        "choices": list(q.choices),
        "objects": list(q.objects),
        "high_idx": q.high_idx,
        "annotation_idx": q.annotation_idx,
    }


__all__ = ["DEFAULT_QTYPES", "GENERATOR_VERSION", "episode_rng", "generate", "generate_qas"]


class _CallableModule(types.ModuleType):
    """``qagen.generate`` names this module once it is imported; calling it calls :func:`generate`."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return generate(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
