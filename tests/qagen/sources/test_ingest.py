"""Ingest: archives → one episodes table per split, quarantining what cannot be used."""

from __future__ import annotations

import tarfile

import orjson
import pyarrow.parquet as pq
import pytest
import zstandard

from qagen.sources.alfred import AlfredSource
from qagen.sources.episode import NAV_ACTIONS
from qagen.sources.ingest import EPISODES_SCHEMA, episodes_path, ingest, read_episodes

from .test_episode import small_traj


def _write_archive(folder, split, members: dict[str, bytes]):
    folder.mkdir(parents=True, exist_ok=True)
    tar_path = folder / f"json_2.1.0_{split}.tar"
    with tarfile.open(tar_path, "w") as tar:
        for name, data in members.items():
            info = tarfile.TarInfo(f"data/json_2.1.0/{split}/{name}/traj_data.json")
            info.size = len(data)
            import io

            tar.addfile(info, io.BytesIO(data))
    cctx = zstandard.ZstdCompressor()
    (folder / f"json_2.1.0_{split}.tar.zst").write_bytes(cctx.compress(tar_path.read_bytes()))
    tar_path.unlink()


def test_ingest_quarantines_bad_members(tmp_path):
    good = small_traj()
    other = small_traj()
    other["task_id"] = "trial_T0001_test"
    _write_archive(tmp_path / "alfred", "valid_seen", {
        "task-b/trial_T0001_test": orjson.dumps(other),
        "task-a/trial_T0000_test": orjson.dumps(good),
        "task-c/trial_T0002_bad": orjson.dumps(good)[:100],
    })
    out = ingest(tmp_path / "alfred", ["valid_seen"], tmp_path / "work", progress=False)
    table = pq.read_table(out["valid_seen"])
    assert table.schema.equals(EPISODES_SCHEMA)
    rows = read_episodes(tmp_path / "work", "valid_seen")
    assert [r.task_path for r in rows] == sorted(r.task_path for r in rows)
    by = {r.task_path: r for r in rows}
    assert by["task-a/trial_T0000_test"].status == "ok"
    assert by["task-a/trial_T0000_test"].load().episode_id == "trial_T0000_test"
    bad = by["task-c/trial_T0002_bad"]
    assert bad.status == "quarantined" and "invalid JSON" in bad.reason
    assert bad.episode_id == "trial_T0002_bad"


def test_ingest_skips_unchanged_inputs(tmp_path):
    _write_archive(tmp_path / "alfred", "valid_seen", {"t/trial_T0000_test": orjson.dumps(small_traj())})
    ingest(tmp_path / "alfred", ["valid_seen"], tmp_path / "work", progress=False)
    p = episodes_path(tmp_path / "work", "valid_seen")
    before = p.stat().st_mtime_ns
    ingest(tmp_path / "alfred", ["valid_seen"], tmp_path / "work", progress=False)
    assert p.stat().st_mtime_ns == before
    # A changed input is re-ingested.
    other = small_traj()
    other["task_id"] = "trial_T0009_x"
    _write_archive(tmp_path / "alfred", "valid_seen", {"t/trial_T0009_x": orjson.dumps(other)})
    ingest(tmp_path / "alfred", ["valid_seen"], tmp_path / "work", progress=False)
    assert [r.episode_id for r in read_episodes(tmp_path / "work", "valid_seen")] == ["trial_T0009_x"]


def test_duplicate_task_ids_are_quarantined(tmp_path):
    _write_archive(tmp_path / "alfred", "train", {
        "a/trial_T0000_test": orjson.dumps(small_traj()),
        "b/trial_T0000_test": orjson.dumps(small_traj()),
    })
    ingest(tmp_path / "alfred", ["train"], tmp_path / "work", progress=False)
    rows = read_episodes(tmp_path / "work", "train")
    assert [r.status for r in rows] == ["ok", "quarantined"]
    assert "duplicate of a/trial_T0000_test" in rows[1].reason


def test_parts_parse_in_parallel_to_the_same_table(tmp_path):
    members = {}
    for i in range(7):
        t = small_traj()
        t["task_id"] = f"trial_T000{i}_test"
        members[f"task-{6 - i}/trial_T000{i}_test"] = orjson.dumps(t)
    members["task-x/trial_T0003_test"] = members["task-3/trial_T0003_test"]  # a duplicate task_id
    members["task-y/trial_T0009_bad"] = b"{"
    _write_archive(tmp_path / "alfred", "valid_seen", members)
    src = AlfredSource(tmp_path / "alfred")
    parts = [[r.task_path for r in src.iter_split("valid_seen", k, 3)] for k in range(3)]
    assert sorted(sum(parts, [])) == sorted(members) and all(parts)
    paths = [ingest(src, ["valid_seen"], tmp_path / f"w{n}", progress=False, workers=n)["valid_seen"]
             for n in (1, 3)]
    tables = [pq.read_table(p) for p in paths]
    assert tables[0].equals(tables[1])
    rows = read_episodes(tmp_path / "w3", "valid_seen")
    assert [r.status for r in rows].count("quarantined") == 2
    assert [r.task_path for r in rows] == sorted(members)


def test_unpacked_tree_reads_like_archives(tmp_path):
    d = tmp_path / "tree" / "data" / "json_2.1.0" / "valid_unseen" / "task" / "trial_T0000_test"
    d.mkdir(parents=True)
    (d / "traj_data.json").write_bytes(orjson.dumps(small_traj()))
    src = AlfredSource(tmp_path / "tree")
    assert src.kind == "tree"
    [raw] = list(src.iter_split("valid_unseen"))
    assert raw.task_path == "task/trial_T0000_test"


@pytest.mark.alfred
def test_real_valid_and_test_splits(work_dir, alfred):
    rows = read_episodes(work_dir, "valid_seen")
    assert len(rows) == 251 and all(r.status == "ok" for r in rows)
    official = {e["task"] for e in alfred.official_splits()["valid_seen"]}
    assert {r.task_path for r in rows} == official
    ingest(alfred, ["tests_seen"], work_dir, progress=False)
    tests = read_episodes(work_dir, "tests_seen")
    assert len(tests) == 483
    assert all(r.status == "quarantined" and r.reason.startswith("plan: missing") for r in tests)


def test_qa_view_is_the_episode_without_poses_or_navigation(tmp_path):
    _write_archive(tmp_path / "alfred", "valid_seen", {"t/trial_T0000_test": orjson.dumps(small_traj())})
    ingest(tmp_path / "alfred", ["valid_seen"], tmp_path / "work", progress=False)
    [full] = read_episodes(tmp_path / "work", "valid_seen")
    [view] = read_episodes(tmp_path / "work", "valid_seen", qa_view=True)
    assert view.episode is None and full.qa_view is None  # each read only the record asked for
    ep, qa = full.load(), view.load_qa_view()
    assert ep.object_poses and not qa.object_poses
    assert any(a.action == "MoveAhead" for a in ep.low_actions)
    assert [a for a in ep.low_actions if a.action not in NAV_ACTIONS] == list(qa.low_actions)
    assert (qa.high_pddl, qa.annotations, qa.episode_id) == (ep.high_pddl, ep.annotations, ep.episode_id)
    assert qa == ep.qa_view()


def test_an_old_episodes_table_is_refused_with_its_path(tmp_path):
    _write_archive(tmp_path / "alfred", "valid_seen", {"t/trial_T0000_test": orjson.dumps(small_traj())})
    out = ingest(tmp_path / "alfred", ["valid_seen"], tmp_path / "work", progress=False)
    pq.write_table(pq.read_table(out["valid_seen"]).drop_columns(["qa_view"]), out["valid_seen"])
    with pytest.raises(ValueError, match=r"valid_seen\.parquet: columns \['qa_view'\] missing"):
        read_episodes(tmp_path / "work", "valid_seen", qa_view=True)


def test_every_copy_of_a_task_id_after_the_first_ok_one_is_quarantined_without_its_records(tmp_path):
    """The table as marked row by row: sorted by task path, the first ok row of a task_id kept and
    every later ok one quarantined as its duplicate (episode, view and frames null), whatever the
    number of workers the parts are parsed on."""
    from qagen.sources.frames import episodes_with_frames
    from qagen.sources.ingest import _row, episodes_table

    members = {}
    for i in range(5):
        t = small_traj()
        t["task_id"] = f"trial_T000{i}_test"
        members[f"task-{4 - i}/trial_T000{i}_test"] = orjson.dumps(t)
    members["task-0a/trial_T0002_test"] = members["task-2/trial_T0002_test"]
    members["task-9/trial_T0002_test"] = members["task-2/trial_T0002_test"]
    members["task-00/trial_T0004_bad"] = b"{"  # quarantined: sorts first, before its ok namesake
    _write_archive(tmp_path / "alfred", "valid_seen", members)
    src = AlfredSource(tmp_path / "alfred")
    rows = sorted((_row(e, f) for e, f in episodes_with_frames(src, "valid_seen", 0, 1)),
                  key=lambda r: r.task_path)
    first: dict[str, str] = {}
    for i, r in enumerate(rows):
        if r.status == "ok" and r.episode_id in first:
            rows[i] = r.__class__(r.episode_id, r.split, r.task_path, r.scene, "quarantined",
                                  f"task_id: duplicate of {first[r.episode_id]}", r.source, None)
        elif r.status == "ok":
            first[r.episode_id] = r.task_path
    want = episodes_table(rows)
    for n in (1, 2, 3):
        out = ingest(src, ["valid_seen"], tmp_path / f"w{n}", progress=False, workers=n)
        got = pq.read_table(out["valid_seen"])
        assert got.equals(want), n
    marked = [r for r in read_episodes(tmp_path / "w2", "valid_seen") if "duplicate" in r.reason]
    assert [(r.task_path, r.reason) for r in marked] == [
        ("task-2/trial_T0002_test", "task_id: duplicate of task-0a/trial_T0002_test"),
        ("task-9/trial_T0002_test", "task_id: duplicate of task-0a/trial_T0002_test")]
    assert all(r.episode is None and r.qa_view is None for r in marked)
    assert pq.read_table(tmp_path / "w2" / "episodes" / "valid_seen.parquet").column("frames").null_count >= 2
