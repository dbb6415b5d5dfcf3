"""Fitting :class:`qagen.corpus.priors.Priors` on the usable train episodes, per room type: the counts,
then per qtype whose :data:`qagen.corpus.qtypes.TABLE` entry names a :class:`~qagen.corpus.qtypes.PriorFit`
the weights of its positives and the factors on its negatives' draw, so that each type's (or
step's) expected "yes" answers equal its expected "no" answers under the generator's draws."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from operator import attrgetter
from typing import NamedTuple

import numpy as np

from qagen.corpus.questions.objects import IN_SCENE_WEIGHT

from .priors import Priors, RoomPriors
from .qtypes import DEFAULT_MAX_PER_TYPE, TABLE
from .questions import EpisodeFacts, object_negatives, object_positives
from .visibility import Visibility


class _Work:
    """Reused buffers for the repeated :func:`_inclusion` of one mask: a fit calls it 31 times on
    the same shape, and fresh multi-megabyte temporaries cost more in page faults than in
    arithmetic."""

    def __init__(self, mask: np.ndarray):
        self.maskf = mask.astype(float)
        self.W, self.P, self.T = (np.empty(mask.shape) for _ in range(3))
        self.B = np.empty(mask.shape, bool)


def _inclusion(mask: np.ndarray, w: np.ndarray, k: np.ndarray, iters: int = 4, work: _Work | None = None
               ) -> np.ndarray:
    """Inclusion probabilities of drawing k_e of the masked items of each row with weights w
    (probability proportional to size, capped at 1).

    Rows are independent and only a row with a capped item changes its scale c, so after the
    first pass the iterations run on those few rows alone (same operations per row, hence
    the same floats as iterating on the whole matrix). With ``work`` (made for this mask) the
    result is one of its buffers, overwritten by the next call."""
    ws = work if work is not None else _Work(mask)
    W = np.multiply(ws.maskf, w[None, :] if w.ndim == 1 else w, out=ws.W)  # 0 outside the mask
    tot = W.sum(1)
    c = np.divide(k, tot, out=np.zeros_like(tot), where=tot > 0)
    pi = np.multiply(c[:, None], W, out=ws.P)
    # W is 0 outside the mask, so c·W >= 1 only on masked items; rows without a cap keep c.
    rows = np.flatnonzero(np.greater_equal(pi, 1.0, out=ws.B).any(1))
    if iters <= 0 or not len(rows):
        return np.minimum(1.0, pi, out=pi)
    n = len(rows)
    every = n == len(W)  # short plans: every row has a capped step
    if every:
        Wr, kr, cr, x = W, k, c, ws.T
    else:
        Wr = np.take(W, rows, axis=0, out=ws.T[:n])
        kr, cr, x = k[rows], c[rows], ws.W[:n]  # W is spent once Wr is copied
    keep = ws.B[:n]
    width = Wr.shape[1]
    for _ in range(iters):
        np.multiply(cr[:, None], Wr, out=x)
        # An item is capped when min(1, x) >= 1, i.e. x >= 1, which happens on masked items
        # only (Wr is 0 elsewhere and c finite): "keep" is every other item.
        np.less(x, 1.0, out=keep)
        capped = width - np.count_nonzero(keep, axis=1)
        free = np.multiply(Wr, keep, out=x).sum(1)  # Wr with the capped items zeroed
        cr = np.divide(kr - capped, free, out=cr.copy(), where=free > 0)
    if every:
        return np.minimum(1.0, np.multiply(cr[:, None], Wr, out=x), out=x)
    np.minimum(1.0, pi, out=pi)
    pi[rows] = np.minimum(1.0, np.multiply(cr[:, None], Wr, out=x), out=x)
    return pi


# The fits run until the weights stop moving, unbounded in practice: a type a room's episodes
# nearly always (or never) see needs a weight far from 1, and the old bounds of 1e-4…1e4 left
# such types one-sided (measured in docs/v2-negatives.md).
_ROUNDS = 60
_BOUND = 1e12


def _scaled(w: np.ndarray, factor: np.ndarray) -> np.ndarray:
    w = np.clip(w * factor, 1 / _BOUND, _BOUND)
    return w / np.median(w)


def _ratio(yes: np.ndarray, no: np.ndarray) -> np.ndarray:
    """no / yes per item; an item never a "no" has its positives pushed down, one never a "yes"
    is left alone."""
    return np.where((yes > 0) & (no > 0), no / np.maximum(yes, 1e-12), np.where(yes > 0, 1e-3, 1.0))


class FitInput(NamedTuple):
    """What the fit reads of one usable train episode before its room type's object universe is
    known (a build gathers them a chunk of episodes at a time)."""

    episode_id: str
    steps: tuple[tuple[str, str], ...]  # (verb, converted text) of each plan step
    done: frozenset[str]  # EpisodeFacts.done
    visibility: Visibility

    @classmethod
    def of(cls, facts: EpisodeFacts, vis: Visibility) -> FitInput:
        return cls(facts.episode_id, tuple((s.verb, s.text) for s in facts.steps), facts.done, vis)


class TrainEpisode(NamedTuple):
    """What the priors read of one usable train episode."""

    episode_id: str
    steps: tuple[tuple[str, str], ...]  # (verb, converted text) of each plan step
    done: frozenset[str]  # EpisodeFacts.done: the steps that are never its negatives (step_negative)
    seen: frozenset[str]  # Visibility.seen: its object positives
    negatives: tuple[str, ...]  # object_negatives(visibility, universe)
    room: int = 0  # Visibility.room
    in_scene: frozenset[str] = frozenset()  # its negatives of its own scene (IN_SCENE_WEIGHT)

    @classmethod
    def of(cls, facts: EpisodeFacts, vis: Visibility, universe: tuple[str, ...]) -> TrainEpisode:
        """``universe``: :func:`train_universe` of the train episodes of its room type, as the
        generator will see it in :attr:`RoomPriors.object_universe`."""
        return cls.of_input(FitInput.of(facts, vis), universe)

    @classmethod
    def of_input(cls, i: FitInput, universe: tuple[str, ...]) -> TrainEpisode:
        vis = i.visibility
        neg = tuple(object_negatives(vis, universe))
        return cls(i.episode_id, i.steps, i.done, frozenset(object_positives(vis)), neg, vis.room,
                   frozenset(neg) & vis.scene)


def train_universe(visibilities: Iterable[Visibility]) -> tuple[str, ...]:
    """The object types negatives are drawn from: every type seen in a usable train episode
    (of one room type: the same set as :attr:`RoomPriors.object_universe` of its priors)."""
    return tuple(sorted(set().union(*(v.seen for v in visibilities))))


def _object_problem(eps: Sequence[TrainEpisode], seen: dict[str, int]):
    types = sorted(t for t, c in seen.items() if c > 0)
    idx = {t: i for i, t in enumerate(types)}
    E, T = len(eps), len(types)
    P = np.zeros((E, T), bool)
    N = np.zeros((E, T), bool)
    S = np.zeros((E, T), bool)
    for M, of in ((P, attrgetter("seen")), (N, attrgetter("negatives")), (S, attrgetter("in_scene"))):
        cols = [[idx[t] for t in of(ep) if t in idx] for ep in eps]
        rows = np.repeat(np.arange(E), [len(c) for c in cols])
        M[rows, np.fromiter((i for c in cols for i in c), dtype=np.int64, count=len(rows))] = True
    # The negatives' draw weights, as object_negatives' generator draws them.
    f_w = np.array([seen[t] for t in types], float)[None, :] * np.where(S, IN_SCENE_WEIGHT, 1.0)
    return types, P, N, S, f_w


def _object_fit(problem, fit, cap: int) -> tuple[dict[str, float], dict[str, float]]:
    """Per type a weight for drawing it as a positive and a factor on its weight as a negative,
    fitted together so that its expected "yes" and "no" counts meet: positive weights alone
    cannot balance a type that is a candidate negative far more often than it is seen (a cart
    in a bathroom), so each round moves both sides a quarter of the log-ratio."""
    types, P, N, S, f_w = problem
    n = N.sum(1)
    n = n if fit.negatives is None else fit.negatives(n, S.sum(1))
    k = np.minimum(cap // fit.per, np.minimum(P.sum(1), n)).astype(float)
    pos_work, neg_work = _Work(P), _Work(N)
    w, v = np.ones(len(types)), np.ones(len(types))
    for _ in range(_ROUNDS):
        yes = _inclusion(P, w, k, work=pos_work).sum(0)
        no = _inclusion(N, f_w * v[None, :], k, work=neg_work).sum(0)
        step = _ratio(yes, no) ** 0.25
        w, v = _scaled(w, step), _scaled(v, 1 / step)
    return dict(zip(types, w.tolist(), strict=True)), dict(zip(types, v.tolist(), strict=True))


def _step_problem(eps: Sequence[TrainEpisode], counts: dict[str, int], verbs: dict[str, str]):
    texts = sorted(counts)
    idx = {t: i for i, t in enumerate(texts)}
    verb_names = sorted(set(verbs.values()))
    vidx = np.array([verb_names.index(verbs[t]) for t in texts])
    cnt = np.array([counts[t] for t in texts], float)
    E = len(eps)
    plans = [sorted({idx[t] for _, t in ep.steps}) for ep in eps]
    L = max(len(p) for p in plans)
    U = np.zeros((E, L), int)
    M = np.zeros((E, L), bool)
    for e, p in enumerate(plans):
        U[e, : len(p)] = p
        M[e, : len(p)] = True
    done_e, done_s = [], []  # the steps each episode did (never its negatives)
    for e, ep in enumerate(eps):
        # sorted: a set's order follows the process's string hash seed, and the sums over these
        # pairs (np.subtract.at, np.bincount) round by their order (PYTHONHASHSEED=37 moved a
        # weight in its sixth digit)
        for t in sorted(ep.done):
            if t in idx:
                done_e.append(e)
                done_s.append(idx[t])
    done_e, done_s = np.array(done_e, int), np.array(done_s, int)
    return texts, vidx, cnt, verb_names, U, M, done_e, done_s


def _step_expected(problem, k: np.ndarray, w: np.ndarray, v: np.ndarray, work: _Work | None = None):
    """Expected "yes" and "no" count per step text, drawing ``k`` positives per episode with
    weights ``w`` and each positive's same-verb negative by train count times ``v``."""
    texts, vidx, cnt, verb_names, U, M, done_e, done_s = problem
    E, L = M.shape
    pi = _inclusion(M, w[U], k, work=work)
    n_v = np.zeros((E, len(verb_names)))
    np.add.at(n_v, (np.repeat(np.arange(E), L)[M.ravel()], vidx[U[M]]), pi[M])
    mass = cnt * v
    # z[e, verb]: negative mass of the verb the episode did not do (its draws' normaliser).
    z = np.tile(np.bincount(vidx, weights=mass, minlength=len(verb_names)), (E, 1))
    np.subtract.at(z, (done_e, vidx[done_s]), mass[done_s])
    r = n_v / np.maximum(z, 1e-9)
    own = np.bincount(done_s, weights=r[done_e, vidx[done_s]], minlength=len(texts))
    no = mass * (r.sum(0)[vidx] - own)
    yes = np.bincount(U[M], weights=pi[M], minlength=len(texts))
    return yes, no


def _step_fit(problem, fit, cap: int) -> tuple[dict[str, float], dict[str, float]]:
    """Per step text a weight for drawing it as a positive and a factor on its train count as
    a negative, fitted together as the object ones (:func:`_object_fit`): a step repeated in its
    plans ("go to the countertop" twice) is drawn as a negative by its count but asked once."""
    texts, M = problem[0], problem[5]
    k = np.minimum(cap // fit.per, M.sum(1)).astype(float)
    work = _Work(M)
    w, v = np.ones(len(texts)), np.ones(len(texts))
    for _ in range(_ROUNDS):
        yes, no = _step_expected(problem, k, w, v, work)
        step = np.where((yes > 0) & (no > 0), no / np.maximum(yes, 1e-12), 1.0) ** 0.25
        w, v = _scaled(w, step), _scaled(v, 1 / step)
    return dict(zip(texts, w.tolist(), strict=True)), dict(zip(texts, v.tolist(), strict=True))


def train_episodes(facts: Iterable[EpisodeFacts], vis: dict[str, Visibility]) -> list[TrainEpisode]:
    """What the fit reads of the usable train episodes of one room type (``facts``: their
    :class:`EpisodeFacts`, ``vis``: their visibility by episode id): the room type's object
    universe is the types seen in these episodes."""
    return fit_episodes([FitInput.of(f, vis[f.episode_id]) for f in facts])


def fit_episodes(inputs: Sequence[FitInput]) -> list[TrainEpisode]:
    """:func:`train_episodes` of the :class:`FitInput` of one room type's usable train episodes."""
    universe = train_universe(i.visibility for i in inputs)
    return [TrainEpisode.of_input(i, universe) for i in inputs]


def compute_priors(facts: Sequence[EpisodeFacts], vis: dict[str, Visibility],
                   max_per_type: int = DEFAULT_MAX_PER_TYPE) -> Priors:
    """Priors from the usable train episodes and their visibility: per room type
    (:attr:`Visibility.room`), :func:`fit_room` of its :func:`train_episodes`."""
    by_room: dict[int, list[EpisodeFacts]] = {}
    for f in facts:
        by_room.setdefault(vis[f.episode_id].room, []).append(f)
    if not by_room:
        raise ValueError("no usable train episodes to compute priors from")
    return Priors(max_per_type, {r: fit_room(train_episodes(fs, vis), max_per_type)
                                 for r, fs in sorted(by_room.items())})


def fit_priors(episodes: Sequence[TrainEpisode], max_per_type: int = DEFAULT_MAX_PER_TYPE) -> Priors:
    """Priors from what :class:`TrainEpisode` keeps of each usable train episode, in any
    order: :func:`fit_room` of each room type's."""
    if not episodes:
        raise ValueError("no usable train episodes to compute priors from")
    by_room: dict[int, list[TrainEpisode]] = {}
    for e in episodes:
        by_room.setdefault(e.room, []).append(e)
    return Priors(max_per_type, {r: fit_room(by_room[r], max_per_type) for r in sorted(by_room)})


def fit_room(episodes: Sequence[TrainEpisode], max_per_type: int = DEFAULT_MAX_PER_TYPE) -> RoomPriors:
    """One room type's priors from its train episodes, in any order: the counts, then one
    weight fit per qtype whose :data:`qagen.corpus.qtypes.TABLE` entry names a
    :class:`~qagen.corpus.qtypes.PriorFit`, for that qtype's cap (qtypes with the same PriorFit
    and cap share one fit)."""
    eps = sorted(episodes, key=lambda e: e.episode_id)
    seen = Counter(t for e in eps for t in e.seen)
    counts = Counter(t for e in eps for _, t in e.steps)
    verbs = {t: v for e in eps for v, t in e.steps}
    pri = RoomPriors(max_per_type, len(eps), dict(sorted(seen.items())), dict(sorted(counts.items())),
                     dict(sorted(verbs.items())))
    fits = {q.name: q.prior for q in TABLE.values() if q.prior is not None}
    problems = {"object": lambda: _object_problem(eps, pri.object_seen),
                "step": lambda: _step_problem(eps, pri.step_counts, pri.step_verbs)}
    problem = {w: problems[w]() for w in sorted({f.weights for f in fits.values()})}
    fit_of = {q: (f, TABLE[q].cap(max_per_type)) for q, f in fits.items()}
    done = {(f, c): _FIT[f.weights](problem[f.weights], f, c) for f, c in dict.fromkeys(fit_of.values())}
    for q, f in fits.items():
        pos, neg = done[fit_of[q]]
        if f.weights == "object":
            pri.object_weights[q], pri.object_neg_weights[q] = pos, neg
        else:
            pri.step_weights[q], pri.step_neg_weights[q] = pos, neg
    return pri


_FIT = {"object": _object_fit, "step": _step_fit}


__all__ = ["FitInput", "TrainEpisode", "compute_priors", "fit_episodes", "fit_priors", "fit_room",
           "train_episodes", "train_universe"]
