"""Frame selection and the three feature sources."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from qagen.train.features import (
    BlindFeatures,
    FeatureMissing,
    PrecomputedFeatures,
    SymbolicFeatures,
    select_frames,
)

pytestmark = pytest.mark.train


def test_select_frames_keeps_short_sequences():
    x = np.arange(5, dtype=np.float32)[:, None]
    assert np.array_equal(select_frames(x, 8, "max"), x)


def test_select_frames_windows():
    x = np.zeros((10, 3), np.float32)
    x[1, 0] = 1  # seen only in state 1: window max must keep it, picking the first of each window loses it
    x[7, 2] = 1
    mx = select_frames(x, 4, "max")
    assert mx.shape == (4, 3)
    assert mx[:, 0].tolist() == [1, 0, 0, 0] and mx[:, 2].tolist() == [
        0,
        0,
        1,
        0,
    ]  # windows [0,2) [2,5) [5,8) [8,10)
    pick = select_frames(np.arange(10, dtype=np.float32)[:, None], 4, "pick")
    assert pick[:, 0].tolist() == [0, 2, 5, 8]  # window starts: linspace(0, 10, 5) rounded


def test_symbolic_multi_hot_and_action(corpus):
    _, replay = corpus
    src = SymbolicFeatures.from_train(replay, max_frames=1000, pool="max")
    types, actions = src.vocab["types"], src.vocab["actions"]
    assert types == sorted(types) and "End" in actions
    assert src.shape == (len(types) + len(actions), 1, 1)
    d = pq.read_table(replay / "states/valid_seen.parquet").to_pylist()
    ep = d[0]["episode_id"]
    rows = sorted((r for r in d if r["episode_id"] == ep), key=lambda r: r["state_idx"])
    f = src.frames("valid_seen", ep)
    assert f.shape == (len(rows), *src.shape)
    for k, r in enumerate(rows):
        on = {i for i in np.flatnonzero(f[k, :, 0, 0])}
        want = {types.index(t) for t in r["visible_types"]} | {len(types) + actions.index(r["action"])}
        assert on == want


def test_symbolic_missing_episode(corpus):
    _, replay = corpus
    src = SymbolicFeatures.from_train(replay, 8, "max")
    with pytest.raises(FeatureMissing, match="no states for episode nope"):
        src.frames("train", "nope")


def test_blind_is_the_same_for_every_episode():
    b = BlindFeatures((7, 2, 2))
    a, c = b.frames("train", "x"), b.frames("valid_seen", "y")
    assert a.shape == (1, 7, 2, 2) and not a.any() and np.array_equal(a, c)


def test_precomputed_layouts(tmp_path):
    (tmp_path / "train").mkdir()
    torch.save(torch.randn(40, 8, 7, 7), tmp_path / "train/ep1.pt")
    torch.save({"features": torch.randn(3, 8)}, tmp_path / "train/ep2.pt")  # [T, C] → 1×1 grid
    alfred = tmp_path / "train/task-A/trial_3"
    alfred.mkdir(parents=True)
    torch.save(torch.randn(5, 8, 7, 7), alfred / "feat_conv.pt")  # ALFRED's own layout
    src = PrecomputedFeatures(tmp_path, max_frames=16, pool="pick")
    assert src.infer_shape("train", [("ep1", "")]) == (8, 7, 7)
    assert src.frames("train", "ep1").shape == (16, 8, 7, 7)
    assert src.frames("train", "ep3", "task-A/trial_3").shape == (5, 8, 7, 7)
    with pytest.raises(ValueError, match=r"ep2.pt: frame shape \[8, 1, 1\], expected \[8, 7, 7\]"):
        src.frames("train", "ep2")
    with pytest.raises(FeatureMissing):
        src.frames("train", "ep9")


def test_precomputed_rejects_pickled_objects(tmp_path):
    (tmp_path / "train").mkdir()
    torch.save({"features": torch.zeros(2, 3), "obj": object()}, tmp_path / "train/ep.pt")
    src = PrecomputedFeatures(tmp_path, 4, "pick")
    with pytest.raises(Exception, match="(?i)weights_only|unsupported|global"):
        src.frames("train", "ep")
