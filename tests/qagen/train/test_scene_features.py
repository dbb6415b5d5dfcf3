"""The ``scene`` arm: one frame per episode with its room type and scene, nothing of the episode."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qagen.plumbing.fileio import write_parquet
from qagen.train.features import FeatureMissing, SceneFeatures, features_from_description, make_features

from .synth import write_corpus

pytestmark = pytest.mark.train

# Train: two kitchens, a living room, a bedroom. valid_seen reuses train scenes; valid_unseen
# has an unseen kitchen and a bathroom (a room type train never had).
SCENES = {
    "train": ["FloorPlan1", "FloorPlan5", "FloorPlan201", "FloorPlan301"],
    "valid_seen": ["FloorPlan5", "FloorPlan201", "FloorPlan1"],
    "valid_unseen": ["FloorPlan10", "FloorPlan402", "FloorPlan10"],
}


@pytest.fixture(scope="module")
def placed(tmp_path_factory):
    """The synthetic trainer corpus, its episodes moved to the scenes above (by sorted id)."""
    release, replay = write_corpus(tmp_path_factory.mktemp("scene"))
    where = {}
    for split, scenes in SCENES.items():
        path = release / split / "part-00000.parquet"
        t = pq.read_table(path)
        eps = sorted(set(t.column("episode_id").to_pylist()))
        scene_of = {ep: scenes[i % len(scenes)] for i, ep in enumerate(eps)}
        where[split] = scene_of
        col = pa.array([scene_of[e] for e in t.column("episode_id").to_pylist()], pa.string())
        write_parquet(path, t.set_column(t.schema.get_field_index("scene"), "scene", col))
    return release, replay, where


def _on(frame: np.ndarray) -> set[int]:
    assert frame.shape[0] == 1 and frame.shape[2:] == (1, 1)
    return set(np.flatnonzero(frame[0, :, 0, 0]).tolist())


def test_vocabularies_come_from_train(placed):
    release, _, _ = placed
    src = SceneFeatures.from_train(release)
    assert src.vocab == {"rooms": [0, 2, 3], "scenes": sorted(SCENES["train"])}
    assert src.shape == (3 + 4, 1, 1)


def test_frame_is_room_one_hot_plus_scene_one_hot(placed):
    release, _, where = placed
    src = SceneFeatures.from_train(release)
    rooms, scenes = src.vocab["rooms"], src.vocab["scenes"]
    for split in ("train", "valid_seen"):
        for ep, scene in where[split].items():
            want = {rooms.index(int(scene[9:]) // 100), len(rooms) + scenes.index(scene)}
            assert _on(src.frames(split, ep)) == want, (split, ep, scene)
    # Two episodes in the same scene get the same frame, whatever they did.
    same = [ep for ep, s in where["train"].items() if s == "FloorPlan1"]
    assert len(same) >= 2
    assert np.array_equal(src.frames("train", same[0]), src.frames("train", same[1]))


def test_unseen_scene_has_only_its_room_and_an_unseen_room_nothing(placed):
    release, _, where = placed
    src = SceneFeatures.from_train(release)
    scenes = set(where["valid_unseen"].values())
    assert "FloorPlan10" in scenes and len(scenes) > 1, scenes  # both branches below are met
    for ep, scene in where["valid_unseen"].items():
        on = _on(src.frames("valid_unseen", ep))
        assert on == ({src.vocab["rooms"].index(0)} if scene == "FloorPlan10" else set()), scene


def test_missing_episode_and_description_round_trip(placed, cfg_factory):
    release, _, where = placed
    src = SceneFeatures.from_train(release)
    with pytest.raises(FeatureMissing, match="no rows .* for episode nope"):
        src.frames("valid_seen", "nope")
    cfg = cfg_factory(release=str(release), features="scene", replay=None)
    again = features_from_description(src.describe(), cfg)
    ep = next(iter(where["valid_seen"]))
    assert again.shape == src.shape and np.array_equal(
        again.frames("valid_seen", ep), src.frames("valid_seen", ep)
    )
    assert make_features(cfg, []).describe() == src.describe()


def test_rows_without_a_scene_column_are_a_clear_error(tmp_path):
    release, _ = write_corpus(tmp_path)
    path = release / "train" / "part-00000.parquet"
    t = pq.read_table(path)
    write_parquet(path, t.drop_columns(["scene"]))
    with pytest.raises(ValueError, match="part-00000.parquet: columns 'episode_id' and 'scene' needed"):
        SceneFeatures.from_train(release)


def test_cli_trains_and_evaluates_the_scene_arm_without_a_replay(placed, tmp_path):
    from qagen.cli import app

    release, _, where = placed
    args = ["train", "--release", str(release), "--features", "scene", "--out", str(tmp_path / "r")]
    run = CliRunner().invoke(app, [*args, "--epochs", "1", "--threads", "1"])
    assert run.exit_code == 0, run.output
    assert "trained 8 episodes" in run.output
    ev = CliRunner().invoke(
        app,
        ["eval", str(tmp_path / "r"), "--out", str(tmp_path / "e"), "--splits", "valid_seen,valid_unseen"],
    )
    assert ev.exit_code == 0, ev.output
    assert "features scene" in ev.output
    preds = pq.read_table(tmp_path / "e/predictions/valid_unseen.parquet")
    assert set(pc.unique(preds.column("episode_id")).to_pylist()) == set(where["valid_unseen"])
