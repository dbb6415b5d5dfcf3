"""Fidelity floors of the geometry replay against what ALFRED recorded, on the real valid splits."""

from __future__ import annotations

import pytest

from replay import fidelity_report, run_replay

from ..documented import (
    FIDELITY_FLOORS,
    MAX_MEDIAN_PICKUP_ERROR_PX,
    MIN_MEDIAN_IOU,
    MIN_TYPE_IOU,
    MIN_TYPE_N,
    TRUSTED_PRECISION,
)

pytestmark = pytest.mark.alfred
SPLITS = ("valid_seen", "valid_unseen")


@pytest.fixture(scope="module")
def report(work_dir, alfred):
    run_replay(list(SPLITS), work_dir, alfred=alfred, backend="geometry", progress=False)
    return fidelity_report(work_dir, alfred=alfred)


@pytest.mark.parametrize("split", SPLITS)
def test_floors_hold(report, split):
    m = report["splits"][split]["geometry"]
    assert m["quarantined"] == 0
    assert m["goto_steps"] > 700 and m["interactions"] > 1500 and m["first_pickups"] > 200
    assert m["receptacles"] > 50  # valid_unseen has only 4 scenes
    for key, floor in FIDELITY_FLOORS.items():
        assert m[key] >= floor, (key, m[key])
    assert m["median_pickup_error_px"] < MAX_MEDIAN_PICKUP_ERROR_PX
    assert all(m["passes"].values())


@pytest.mark.parametrize("split", SPLITS)
def test_visible_sets_are_neither_thin_nor_absurdly_fat(report, split):
    t = report["splits"][split]["geometry"]["types_seen_per_episode"]
    v = report["splits"][split]["geometry"]["visible_objects_per_state"]
    assert t["p10"] >= 5 and t["p50"] >= 10  # an episode walks past a good part of the room...
    assert t["p100"] <= 60 and v["p50"] <= 20  # ...but a state does not see the whole scene


def test_report_files(report, work_dir):
    assert (work_dir / "report.json").exists()
    md = (work_dir / "report.md").read_text()
    assert "| valid_seen | geometry |" in md and "| valid_unseen | geometry |" in md


@pytest.mark.parametrize("split", SPLITS)
def test_target_boxes_agree_with_the_recorded_ones(report, split):
    b = report["splits"][split]["geometry"]["boxes"]
    assert b["all"]["n"] > 700 and b["movable"]["n"] > 300 and b["edge_cut"]["n"] > 300
    assert b["all"]["median_iou"] >= MIN_MEDIAN_IOU
    assert b["movable"]["median_iou"] >= MIN_MEDIAN_IOU
    weak = {t: r["median_iou"] for t, r in b["types"].items() if r["movable"] and r["n"] >= MIN_TYPE_N}
    assert len(weak) >= 5 and min(weak.values()) >= MIN_TYPE_IOU, weak
    assert 0.8 <= b["all"]["width_ratio"] <= 1.25 and 0.8 <= b["all"]["height_ratio"] <= 1.25
    assert b["all"]["centre_error_px"] < 10


@pytest.mark.parametrize("split", SPLITS)
def test_near_objects_hold_the_visible_ones_and_more(report, work_dir, split):
    import pyarrow.parquet as pq

    cols = ["visible_object_ids", "near_objects"]
    st = pq.read_table(work_dir / "states" / f"{split}.parquet", columns=cols)
    vis, near = st["visible_object_ids"].to_pylist(), st["near_objects"].to_pylist()
    assert all(set(v) <= set(n) for v, n in zip(vis, near, strict=True))
    extra = sum(len(n) - len(v) for v, n in zip(vis, near, strict=True))
    assert extra > 0.2 * sum(len(v) for v in vis)  # the margin widens the sets, not by a trifle


def test_scene_rows_carry_the_instances_and_the_model_version(report, work_dir):
    import pyarrow.parquet as pq

    from replay.objects import REPLAY_MODEL_VERSION
    from replay.run import REPLAY_VERSION

    for split in SPLITS:
        sc = pq.read_table(work_dir / "scenes" / f"{split}.parquet").to_pylist()
        for r in sc:
            assert r["model_version"] == REPLAY_MODEL_VERSION
            assert set(r["unplaced_types"]) <= set(r["object_types"])
            placed = {i.split("|")[0] for i in r["object_ids"]}
            # every type not listed as unplaced has its instances among the object ids
            assert set(r["object_types"]) - set(r["unplaced_types"]) <= placed
    from qagen.plumbing.fileio import read_json

    m = read_json(work_dir / "manifest.json")
    assert (m["replay_version"], m["replay_model_version"]) == (REPLAY_VERSION, REPLAY_MODEL_VERSION)


def test_containment_is_graded_and_trusted_types_hold_their_floor(report):
    """The containment table is in the report, and every type the replay trusts to hide what
    it holds keeps its precision floor on both held-out splits (the v2 guess: drawers 0.11) and
    finds every object the expert took out of one (an object inside a shut fridge is never seen)."""
    from replay.containment import TRUSTED_CONTAINERS

    c = report["containment"]
    assert set(c["table"]) == set(SPLITS)
    assert set(c["trusted"]) == TRUSTED_CONTAINERS
    for split in SPLITS:
        for t in TRUSTED_CONTAINERS:
            m = c["table"][split][t]
            assert m["inferred"] >= 1 and m["precision"] >= TRUSTED_PRECISION, (split, t, m)
            assert m["positives"] >= 1 and m["recall"] == 1.0, (split, t, m)
        for m in c["table"][split].values():
            assert m["correct"] <= m["inferred"] and m["found"] <= m["positives"]
