"""validate's evidence check certifies rows on arrays and reads the rest one at a time: a row is
certified only where the row-at-a-time reading finds nothing wrong, on the shipped release's
rows (both configs) and on thousands of them tampered with, and the report is that reading's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from qagen.plumbing.fileio import read_json
from qagen.release.configs import release_types
from qagen.release.episodes_check import _episode_index, _episode_spans, _problem, check_evidence
from qagen.release.evidence_arrays import EpisodeArrays, certified
from qagen.release.rowcheck import MAX_LISTED
from qagen.release.stats import read_split
from qagen.release.validate import Report

RELEASE = Path(__file__).resolve().parents[3] / "releases" / "v7"
COLUMNS = ["question_id", "split", "episode_id", "qtype", "answer", "objects", "high_idx", "evidence_states"]


def _release(root: Path, split: str = "valid_unseen") -> tuple[pa.Table, pa.Table]:
    manifest = read_json(root / "manifest.json")
    rows = read_split(root, split, COLUMNS, manifest)
    episodes = pa.concat_tables(pq.read_table(root / sh["path"]) for sh in manifest["episode_shards"]
                                if sh["split"] == split)
    return rows, episodes


def _one_at_a_time(rows: pa.Table, episodes: pa.Table) -> list[str | None]:
    """Each row's problem as the row-at-a-time reading words it (None: none)."""
    spans = _episode_spans(episodes, Report("r"))
    index = _episode_index(episodes, spans, sorted(spans))
    return [_problem(r, *index[(r["split"], r["episode_id"])]) for r in rows.to_pylist()]


def _tampered(rows: pa.Table, episodes: pa.Table, n: int, seed: int) -> pa.Table:
    """``n`` rows drawn from ``rows``, each changed one way a broken build could change it."""
    rng = np.random.default_rng(seed)
    steps = {}  # episode → its plan step per state
    for e, h in zip(episodes.column("episode_id").to_pylist(), episodes.column("high_idx").to_pylist(),
                    strict=True):
        steps.setdefault(e, []).append(h)
    out = []
    for r in rows.take(pa.array(rng.choice(rows.num_rows, n))).to_pylist():
        ev, how = list(r["evidence_states"]), int(rng.integers(11))
        if how == 0 and ev:
            ev.pop(int(rng.integers(len(ev))))  # a state left out
        elif how == 1:
            ev = sorted(set(ev) | {int(rng.integers(0, max(ev, default=5) + 3))})  # one state too many
        elif how == 2:
            ev = [k + 1 for k in ev]  # shifted by a state
        elif how == 3:
            ev = ev[::-1]  # out of order
        elif how == 4:
            ev = ev + ev[-1:]  # a state twice
        elif how == 5:
            ev = ev + [10_000]  # beyond the episode
        elif how == 6:
            r["answer"] = "no" if r["answer"] != "no" else "yes"
        elif how == 7 and r["high_idx"] is not None:
            r["high_idx"] += int(rng.choice([-1, 1]))
        elif how == 8:
            r["objects"] = r["objects"][::-1]
        elif how == 9:  # every state of some plan step (another's, or an answer's other side)
            own = steps[r["episode_id"]]
            h = int(rng.choice(sorted(set(own))))
            ev = [k for k, s in enumerate(own) if s == h]
        else:
            ev = []
        r["evidence_states"] = ev
        out.append(r)
    return pa.Table.from_pylist(out, schema=rows.schema)


@pytest.mark.parametrize("config", ["", "extended"])
def test_certified_rows_are_those_the_row_at_a_time_reading_passes(config):
    root = RELEASE / config if config else RELEASE
    with release_types(root):  # the extended config's types known, their rules read
        _check(*_release(root), seed=len(config))


def _check(rows: pa.Table, episodes: pa.Table, seed: int) -> None:
    arrays = EpisodeArrays.of(episodes, _episode_spans(episodes, Report("r")))
    ok = certified(rows, arrays)
    assert ok.all()  # the release's own rows: every one certified, none left to the slow reading
    assert set(_one_at_a_time(rows, episodes)) == {None}
    bad = _tampered(rows, episodes, 4000, seed)
    ok = certified(bad, arrays)
    want = _one_at_a_time(bad, episodes)
    wrong = [(r["question_id"], w) for r, c, w in zip(bad.to_pylist(), ok, want, strict=True) if c and w]
    assert not wrong  # never certifies a row with a problem
    good = np.array([w is None for w in want])
    assert 0.2 < ok.mean() < 0.9  # the tampering leaves some rows good and makes many bad
    assert (good & ~ok).sum() <= 0.02 * len(ok)  # and the arrays leave few good rows open
    # a good row the arrays leave open is read one at a time: certified is never needed to pass
    report = Report("r")
    check_evidence(bad, episodes, report)
    listed = [p.split(": ", 1)[1] for p in report.problems if not p.startswith("episodes/")]  # not: unasked
    wanted = [w for w in want if w is not None]
    assert listed == wanted[: len(listed)] and len(listed) == min(len(wanted), MAX_LISTED)
    unasked = report.n_problems - len(wanted)
    assert 0 <= unasked <= 5  # besides the rows' problems: at most five episodes asked nothing
