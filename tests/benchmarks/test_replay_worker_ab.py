"""benchmarks/replay_worker_ab.py: a ref's replay package runs beside this checkout's in one
process, on the same chunks in turn, and a side that makes other states tables is refused."""

from __future__ import annotations

import types
from pathlib import Path

import pytest

import replay.run
import replay.worker
from benchmarks.bench_stages import export_ref
from benchmarks.replay_worker_ab import interleaved, load_package
from qagen.sources.ingest import read_episodes
from qagen.sources.registry import open_source
from replay import run_replay

from ..replay.handmade import fetch_apple, low, trajectory, write_tree

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def items(tmp_path_factory):
    root = tmp_path_factory.mktemp("ab")
    ids = [f"trial_T0000_hand_{i:06d}" for i in range(5)]
    trajs = {f"look/{t}": trajectory([*fetch_apple(), *[low("RotateRight", 1)] * i], task_id=t)
             for i, t in enumerate(ids)}
    alfred = write_tree(root / "alfred", {"valid_seen": trajs})
    run_replay(["valid_seen"], root / "replay", alfred=alfred, backend="geometry", progress=False)
    rows = [r for r in read_episodes(root / "replay", "valid_seen") if r.status == "ok"]
    assert len(rows) == 5
    return [(r.episode, r.scene) for r in rows], open_source(alfred)


def test_a_refs_replay_runs_beside_this_one_on_the_same_chunks(items, tmp_path):
    episodes, source = items
    export_ref(ROOT, "HEAD", tmp_path / "ref")
    base = load_package("replay_ab_test_ref", tmp_path / "ref" / "replay")
    import replay_ab_test_ref.run as base_run
    import replay_ab_test_ref.worker as base_worker

    assert base.__file__.startswith(str(tmp_path)) and base_worker.__file__.startswith(str(tmp_path))
    assert base_worker.replay_chunk is not replay.worker.replay_chunk
    ms = interleaved({"before": (base_worker, base_run), "after": (replay.worker, replay.run)}, episodes,
                     source, rounds=2, chunk=2)
    assert set(ms) == {"before", "after"} and all(v > 0 for v in ms.values())


def test_a_side_that_makes_other_tables_is_refused(items):
    episodes, source = items

    def fewer(chunk):
        results, table = replay.worker.replay_chunk(chunk)
        return results, table.slice(1)

    other = types.SimpleNamespace(init_worker=replay.worker.init_worker, replay_chunk=fewer)
    with pytest.raises(AssertionError, match="states tables differ"):
        interleaved({"before": (replay.worker, replay.run), "after": (other, replay.run)}, episodes, source,
                    rounds=1, chunk=2)
