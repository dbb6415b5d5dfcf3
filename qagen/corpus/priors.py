"""Train statistics the negatives and the de-biasing weights are drawn from, per room type
(``qagen.plumbing.rooms.room_type``: a frame shows the room, so a negative or a weight fitted over all
rooms lets the room tell the answer):

* how many train episodes saw each object type (object negatives are drawn in that proportion);
* how often each plan step (verb + arguments, as its converted text) occurs in train plans
  (action negatives are drawn in that proportion);
* per-type and per-step weights for drawing *positives* and factors on their draw as a
  *negative*, fitted on train so that the expected number of "yes" answers of each
  type/step equals its expected number of "no" answers. Without them a blind model learns
  "common type → yes" (the paper's object yes/no blind score is .63).

Saved as ``priors.json`` in a release so valid splits can be rebuilt without train. The fit
itself is :mod:`qagen.corpus.prior_fit`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from qagen.plumbing.fileio import read_json, write_json

PRIORS_VERSION = "2"


@dataclass
class RoomPriors:
    """The priors of one room type, fitted on its train episodes. ``object_neg_weights`` (new in
    generator 2.1) and ``step_neg_weights`` (2.3) scale each type's / step's draw as a negative;
    absent in older priors, read as 1."""

    max_per_type: int
    n_episodes: int
    object_seen: dict[str, int]  # type → train episodes in which it was seen
    step_counts: dict[str, int]  # step text → occurrences in train plans
    step_verbs: dict[str, str]  # step text → verb
    object_weights: dict[str, dict[str, float]] = field(default_factory=dict)  # qtype → type → weight
    step_weights: dict[str, dict[str, float]] = field(default_factory=dict)  # qtype → text → weight
    # qtype → type / step text → factor on its draw weight as a negative (absent: 1)
    object_neg_weights: dict[str, dict[str, float]] = field(default_factory=dict)
    step_neg_weights: dict[str, dict[str, float]] = field(default_factory=dict)
    _cdfs: dict = field(default_factory=dict, repr=False, compare=False)  # step_cdf's, per (verb, qtype)

    # -- lookups used by the generators ----------------------------------------------
    @cached_property
    def object_universe(self) -> tuple[str, ...]:
        return tuple(sorted(t for t, n in self.object_seen.items() if n > 0))

    def step_count(self, text: str) -> int:
        return self.step_counts.get(text, 1)

    @cached_property
    def _by_verb(self) -> dict[str, list[str]]:
        out: dict[str, list[str]] = {}
        for t in sorted(self.step_counts):
            out.setdefault(self.step_verbs[t], []).append(t)
        return out

    def step_texts(self, verb: str) -> list[str]:
        return self._by_verb.get(verb, [])

    def step_neg_weight(self, qtype: str | None, text: str) -> float:
        return self.step_neg_weights.get(qtype, {}).get(text, 1.0) if qtype else 1.0

    def step_cdf(self, verb: str, qtype: str | None = None) -> tuple[list[str], list[float]]:
        """Train step texts of a verb and their cumulative negative draw weights (train count
        times ``qtype``'s fitted factor; a list: draws bisect it one value at a time, where
        numpy's per-call overhead would dominate)."""
        key = (verb, qtype)
        if key not in self._cdfs:
            ts = self._by_verb.get(verb, [])
            weights = [self.step_counts[t] * self.step_neg_weight(qtype, t) for t in ts]
            self._cdfs[key] = (ts, np.cumsum(weights, dtype=float).tolist())
        return self._cdfs[key]

    def to_json(self) -> dict:
        return {
            "max_per_type": self.max_per_type,
            "n_episodes": self.n_episodes,
            "object_seen": dict(sorted(self.object_seen.items())),
            "step_counts": dict(sorted(self.step_counts.items())),
            "step_verbs": dict(sorted(self.step_verbs.items())),
            "object_weights": {q: _rounded(w) for q, w in sorted(self.object_weights.items())},
            "step_weights": {q: _rounded(w) for q, w in sorted(self.step_weights.items())},
            "object_neg_weights": {q: _rounded(w) for q, w in sorted(self.object_neg_weights.items())},
            "step_neg_weights": {q: _rounded(w) for q, w in sorted(self.step_neg_weights.items())},
        }

    @classmethod
    def from_json(cls, d: dict) -> RoomPriors:
        return cls(d["max_per_type"], d["n_episodes"], d["object_seen"], d["step_counts"], d["step_verbs"],
                   d["object_weights"], d["step_weights"], d.get("object_neg_weights", {}),
                   d.get("step_neg_weights", {}))


@dataclass
class Priors:
    """Per room type (0 kitchen, 2 living room, 3 bedroom, 4 bathroom) its :class:`RoomPriors`."""

    max_per_type: int
    rooms: dict[int, RoomPriors]

    @property
    def n_episodes(self) -> int:
        return sum(r.n_episodes for r in self.rooms.values())

    def room(self, room: int) -> RoomPriors:
        """The priors of a room type; a ValueError when train had no episode of it."""
        r = self.rooms.get(room)
        if r is None:
            raise ValueError(f"no train episode of room type {room}: its priors cannot be fitted")
        return r

    # -- persistence ---------------------------------------------------------------------
    def to_json(self) -> dict:
        return {"priors_version": PRIORS_VERSION, "max_per_type": self.max_per_type,
                "rooms": {str(k): self.rooms[k].to_json() for k in sorted(self.rooms)}}

    @classmethod
    def from_json(cls, d: dict) -> Priors:
        if d.get("priors_version") != PRIORS_VERSION:
            raise ValueError(f"priors version {d.get('priors_version')!r}, expected {PRIORS_VERSION!r}")
        return cls(d["max_per_type"], {int(k): RoomPriors.from_json(v) for k, v in d["rooms"].items()})

    def save(self, path: str | Path) -> None:
        write_json(path, self.to_json())

    @classmethod
    def load(cls, path: str | Path) -> Priors:
        return cls.from_json(read_json(path))


def _rounded(w: dict[str, float]) -> dict[str, float]:
    # Six significant digits: the weights only steer sampling, and rounding keeps priors.json
    # stable against last-bit differences between BLAS builds.
    return {k: float(f"{v:.6g}") for k, v in sorted(w.items())}


__all__ = ["PRIORS_VERSION", "Priors", "RoomPriors"]
