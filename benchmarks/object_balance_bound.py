"""How many object yes/no questions a split can keep with every type exactly balanced.

Per split and room type, the largest set of object yes/no questions such that every episode
asks as many "yes" as "no" (at most ``--pairs`` of each, from its own positives, the types it
saw, and its candidate negatives, ``qagen.corpus.questions.object_negatives``) and every object type
is a "yes" exactly as often as a "no" in that room type. This is a circulation in a network
(type → episode for a "yes", episode → type for a "no"), solved as a linear programme whose
vertex solutions are integral. The answer says what exact balance would cost in rows, i.e.
how far from balanced any generator that keeps a release's row counts must stay::

    python benchmarks/object_balance_bound.py --replay build/release-replay \\
        --priors releases/v2/priors.json

Measured for releases/v2 (docs/v2-negatives.md): exact balance keeps 86 % of the rows that
five pairs per episode would give on train, 82 % on valid_seen and 52 % on valid_unseen.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from qagen.corpus.load import load_split
from qagen.corpus.priors import Priors
from qagen.corpus.questions import object_negatives


def balanced_rows(edges_yes: list[tuple[int, int]], edges_no: list[tuple[int, int]], episodes: int,
                  types: int, pairs: int) -> int:
    """The most questions with per-episode and per-type yes = no, at most ``pairs`` yes each."""
    ye, yt = (np.array(x, dtype=int) for x in zip(*edges_yes, strict=True))
    ne, nt = (np.array(x, dtype=int) for x in zip(*edges_no, strict=True))
    ny, nn = len(ye), len(ne)

    def incidence(rows, n_rows, n):
        return sp.csr_matrix((np.ones(n), (rows, np.arange(n))), (n_rows, n))

    a_eq = sp.vstack([sp.hstack([incidence(ye, episodes, ny), -incidence(ne, episodes, nn)]),
                      sp.hstack([incidence(yt, types, ny), -incidence(nt, types, nn)])])
    a_ub = sp.hstack([incidence(ye, episodes, ny), sp.csr_matrix((episodes, nn))])
    cost = -np.concatenate([np.ones(ny), np.zeros(nn)])
    r = linprog(cost, A_ub=a_ub, b_ub=np.full(episodes, pairs), A_eq=a_eq, b_eq=np.zeros(episodes + types),
                bounds=(0, 1), method="highs")
    if r.status != 0:
        raise RuntimeError(r.message)
    return int(round(-r.fun)) * 2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--replay", required=True)
    ap.add_argument("--priors", required=True, help="a release's priors.json (its room universes)")
    ap.add_argument("--splits", default="train,valid_seen,valid_unseen")
    ap.add_argument("--pairs", type=int, default=5)
    args = ap.parse_args()
    pri = Priors.load(args.priors)
    print("| split | room type | episodes | questions at most | balanced at most | share |")
    print("|---|---:|---:|---:|---:|---:|")
    for split in args.splits.split(","):
        by_room: dict[int, list] = {}
        for u in load_split(Path(args.replay), split, False).usable:
            by_room.setdefault(u.visibility.room, []).append(u.visibility)
        for room, vis in sorted(by_room.items()):
            universe = pri.room(room).object_universe
            idx = {t: i for i, t in enumerate(universe)}
            yes, no, most = [], [], 0
            for e, v in enumerate(vis):
                pos = [idx[t] for t in sorted(v.seen) if t in idx]
                neg = [idx[t] for t in object_negatives(v, universe)]
                yes += [(e, t) for t in pos]
                no += [(e, t) for t in neg]
                most += 2 * min(args.pairs, len(pos), len(neg))
            kept = balanced_rows(yes, no, len(vis), len(universe), args.pairs)
            print(f"| {split} | {room} | {len(vis)} | {most:,} | {kept:,} | {kept / max(most, 1):.0%} |")


if __name__ == "__main__":
    main()
