"""The episodes config: one row per replay state, the visibility the answers use, ALFRED's frames."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from qagen.corpus.episode_rows import episode_table
from qagen.corpus.load import load_split
from qagen.corpus.visibility import SURELY_SEEN, UNCERTAIN
from qagen.plumbing.fileio import read_json
from qagen.plumbing.schema import EPISODE_ARROW_SCHEMA
from qagen.sources.frames import split_frames, state_frames
from qagen.sources.ingest import read_frames

from ..shard_edit import split_table


def _episodes(rows):
    by: dict[str, list[dict]] = {}
    for r in rows:
        by.setdefault(r["episode_id"], []).append(r)
    return by


@pytest.mark.parametrize("split", ["train", "valid_seen", "valid_unseen"])
def test_the_rows_hold_the_visibility_the_answers_use(release, replay, split):
    m = read_json(release / "manifest.json")
    (entry,) = [e for e in m["episode_shards"] if e["split"] == split]
    t = pq.read_table(release / entry["path"])
    assert t.schema.remove_metadata().equals(EPISODE_ARROW_SCHEMA) and t.num_rows == entry["rows"]
    se = load_split(replay, split)
    by = _episodes(t.to_pylist())
    assert sorted(by) == sorted(u.episode.episode_id for u in se.usable)
    states = pq.read_table(replay / "states" / f"{split}.parquet").to_pylist()
    assert t.num_rows == len(states)
    with_uncertain = 0
    for u in se.usable:
        rows, vis = by[u.episode.episode_id], u.visibility
        assert [r["state_idx"] for r in rows] == list(range(len(rows)))
        seen = set().union(*(r["seen_types"] for r in rows))
        uncertain = set().union(*(r["uncertain_types"] for r in rows)) - seen
        assert seen == vis.seen and all(vis.state(x) == SURELY_SEEN for x in seen)
        every = vis.scene | vis.seen | vis.maybe_seen
        assert uncertain == {x for x in every if vis.state(x) == UNCERTAIN}
        with_uncertain += bool(uncertain)
        for r in rows:
            assert not set(r["seen_types"]) & set(r["uncertain_types"])
            assert r["frame"] is None  # built without ALFRED
        low = {a.idx: a for a in u.episode.low_actions}  # interactions (the qa view drops navigation)
        for r in rows[:-1]:
            a = low.get(r["state_idx"])
            assert (a is not None) == bool(r["action_targets"])
            if a is not None:
                assert r["action"] == a.action and r["action_targets"][0] == a.object_id.split("|")[0]
        assert rows[-1]["action"] == "End" and rows[-1]["action_targets"] == []
    assert with_uncertain, "the synthetic replay has uncertain types"


@pytest.mark.parametrize("near", [True, False])
def test_each_states_uncertain_types_as_the_replay_tells_them(replay, tmp_path, near):
    """State by state (the table computes them on integer codes): the types of the objects near
    the view and the episode's unplaced types, less those seen there; a replay without
    ``near_objects``: every type of the scene less those seen. Episodes left out of ``usable``
    have no rows, and the rows follow the states in (episode_id, state_idx) order."""
    import shutil

    import pyarrow.compute as pc

    from qagen.plumbing.text import object_type

    split, root = "train", tmp_path / "replay"
    shutil.copytree(replay, root)
    states = pq.read_table(root / "states" / f"{split}.parquet")
    if not near:
        states = states.drop_columns(["near_objects"])
    # the rows in reverse: the table sorts them itself
    backwards = states.take(pa.array(range(states.num_rows - 1, -1, -1)))
    pq.write_table(backwards, root / "states" / f"{split}.parquet")
    usable = load_split(root, split).usable[::2]
    want = {u.episode.episode_id: u for u in usable}
    t = episode_table(root, split, usable).to_pylist()
    ref = states.filter(pc.is_in(states.column("episode_id"), value_set=pa.array(sorted(want)))).to_pylist()
    ref.sort(key=lambda r: (r["episode_id"], r["state_idx"]))
    assert [(r["episode_id"], r["state_idx"]) for r in t] == [(r["episode_id"], r["state_idx"]) for r in ref]
    assert len(t) > 100
    for row, st in zip(t, ref, strict=True):
        vis = want[st["episode_id"]].visibility
        maybe = {object_type(i) for i in st["near_objects"]} | vis.unplaced if near else vis.scene
        assert row["uncertain_types"] == sorted(maybe - set(st["visible_types"]))
        assert row["seen_types"] == st["visible_types"] and row["frame"] is None
    assert any(r["uncertain_types"] for r in t) and any(r["action_targets"] for r in t)


def test_no_plan_or_annotation_text_in_the_rows(release, replay):
    """Nothing a summary or a step's words are made from: no cell holds a space, and no long
    summary, step text or annotation sentence is in the rows' text."""
    t = pq.read_table(release / "episodes/valid_seen/part-00000.parquet")
    cells = set()
    for col in t.column_names:
        for v in t.column(col).to_pylist():
            cells.update(v if isinstance(v, list) else [v])
    words = {c for c in cells if isinstance(c, str)}
    assert words and not any(" " in w for w in words)
    text = " ".join(sorted(words)).lower()
    q = split_table(release, "valid_seen").to_pylist()
    answers = {r["answer"] for r in q if r["qtype"] in ("long_summary", "short_summary")}
    steps = {r["answer"] for r in q if r["category"] in ("temporal",)}
    assert answers and steps
    assert not any(a in text for a in answers | steps)
    for u in load_split(replay, "valid_seen").usable:
        for sents in u.facts.aligned.values():
            assert not any(s in text for s in sents)


def test_state_frames_follow_alfreds_own_choice():
    images = [(0, "000000000.png"), (0, "000000001.png"), (1, "000000002.png"), (2, "000000003.png"),
              (2, "000000004.png"), (2, "000000005.png")]
    # first frame of each low action; the final state is the last frame
    assert state_frames(images, 3) == ("000000000.png", "000000002.png", "000000003.png", "000000005.png")
    assert state_frames([(0, "a.png")], 2) == ("a.png", None, "a.png")


@pytest.mark.alfred
def test_every_state_of_the_valid_splits_has_its_alfred_frame(alfred, tmp_path):
    from replay import run_replay

    run_replay(["valid_seen"], tmp_path, alfred=alfred, backend="geometry", progress=False)
    frames = split_frames(alfred, "valid_seen")
    assert read_frames(tmp_path, "valid_seen") == frames  # ingest kept them: the build reads no source
    se = load_split(tmp_path, "valid_seen")
    t = episode_table(tmp_path, "valid_seen", se.usable, frames).to_pylist()
    by = _episodes(t)
    assert len(by) == len(se.usable) > 200
    for eid, rows in by.items():
        names = [r["frame"] for r in rows]
        assert None not in names and names == sorted(names)  # frames in time order, one per state
        assert names[-1] == frames[eid][-1]
