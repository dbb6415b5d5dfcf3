"""The symbolic frames' target block: what each state's action acts on, from the episodes table."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import shutil

import numpy as np
import orjson
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from qagen.plumbing.fileio import write_parquet
from qagen.train.features import FeatureMissing, SymbolicFeatures
from qagen.train.targets import read_targets, state_targets

pytestmark = pytest.mark.train


def _low(idx, high, action, obj=None, rec=None):
    return {"idx": idx, "high_idx": high, "action": action, "object_id": obj, "receptacle_object_id": rec}


def _episode(n_states: int) -> dict:
    """n_states - 1 low actions: walk (GotoLocation countertop), pick up an apple, put it in the fridge."""
    lows = [_low(k, 0, "MoveAhead") for k in range(n_states - 3)]
    lows.append(_low(n_states - 3, 1, "PickupObject", "Apple|+01.00|+00.90|-00.50"))
    lows.append(
        _low(n_states - 2, 2, "PutObject", "Fridge|-01.00|+00.00|+02.00", "Fridge|-01.00|+00.00|+02.00")
    )
    high = [
        {"high_idx": 0, "action": "GotoLocation", "args": ["countertop"]},
        {"high_idx": 1, "action": "PickupObject", "args": ["apple"]},
        {"high_idx": 2, "action": "PutObject", "args": ["apple", "fridge"]},
    ]
    return {"low_actions": lows, "high_pddl": high}


def test_state_targets_pairs_action_and_object_type():
    t = state_targets(_episode(5))
    assert t == [
        ["GotoLocation:countertop"],
        ["GotoLocation:countertop"],
        ["PickupObject:Apple"],
        ["PutObject:Fridge", "PutObject>Fridge"],
        [],  # the final state: no action taken from it
    ]


def _write_episodes(replay, split, lengths: dict[str, int], status="ok"):
    rows = [
        {"episode_id": ep, "status": status, "episode": orjson.dumps(_episode(n)).decode()}
        for ep, n in lengths.items()
    ]
    write_parquet(replay / "episodes" / f"{split}.parquet", pa.Table.from_pylist(rows))


def _states_lengths(replay, split) -> dict[str, int]:
    eps = pq.read_table(replay / "states" / f"{split}.parquet", columns=["episode_id"]).column(0).to_pylist()
    return {e: eps.count(e) for e in sorted(set(eps))}


def test_symbolic_frames_carry_targets(corpus, tmp_path):
    replay = tmp_path / "replay"
    shutil.copytree(corpus[1], replay)
    for split in ("train", "valid_seen"):
        _write_episodes(replay, split, _states_lengths(replay, split))
    src = SymbolicFeatures.from_train(replay, max_frames=1000, pool="max")
    tg = src.vocab["targets"]
    assert tg == ["GotoLocation:countertop", "PickupObject:Apple", "PutObject:Fridge", "PutObject>Fridge"]
    n = len(src.vocab["types"]) + len(src.vocab["actions"])
    assert src.shape == (n + len(tg), 1, 1)
    ep, length = next(iter(_states_lengths(replay, "valid_seen").items()))
    f = src.frames("valid_seen", ep)[:, n:, 0, 0]
    want = read_targets(replay, "valid_seen")[ep]
    assert [sorted(tg[i] for i in np.flatnonzero(row)) for row in f] == [sorted(w) for w in want]
    assert f[length - 3, tg.index("PickupObject:Apple")] == 1 and f[: length - 3, 1:].sum() == 0


def test_symbolic_targets_must_match_the_states(corpus, tmp_path):
    replay = tmp_path / "replay"
    shutil.copytree(corpus[1], replay)
    _write_episodes(replay, "train", _states_lengths(replay, "train"))
    _write_episodes(
        replay, "valid_seen", {e: n + 1 for e, n in _states_lengths(replay, "valid_seen").items()}
    )
    src = SymbolicFeatures.from_train(replay, max_frames=8, pool="max")
    ep = next(iter(_states_lengths(replay, "valid_seen")))
    with pytest.raises(FeatureMissing, match=f"episode {ep} has .* targets for"):
        src.frames("valid_seen", ep)


def test_no_episodes_table_means_no_target_block(corpus):
    src = SymbolicFeatures.from_train(corpus[1], max_frames=8, pool="max")
    assert src.vocab["targets"] == []
