"""The plain episode format: a hand-written file builds and validates, every rule it breaks is
named with its line and field, and writing an episode in it and reading it back gives the same
record byte for byte."""

from __future__ import annotations

import gzip

import msgspec
import orjson
import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.plumbing.errors import DataError, UsageError
from qagen.plumbing.jsonschemas import checker
from qagen.release.validate import load_schema
from qagen.sources.alfred import AlfredSource
from qagen.sources.base import EpisodeSource, Unreadable
from qagen.sources.episode import EpisodeError
from qagen.sources.export import export_episodes
from qagen.sources.ingest import ingest, read_episodes
from qagen.sources.plain import PlainSource, parse_plain, plain_record
from qagen.sources.registry import open_source

from ...conftest import FIXTURES

HANDMADE = FIXTURES / "plain_episodes.jsonl"


def _lines() -> list[dict]:
    return [orjson.loads(line) for line in HANDMADE.read_bytes().splitlines()]


def _write(path, records) -> None:
    path.write_bytes(b"".join(orjson.dumps(r) + b"\n" for r in records))


def test_every_handmade_line_follows_the_schema():
    check = checker(load_schema("episode.schema.json"))
    assert len(_lines()) >= 2
    for i, rec in enumerate(_lines(), 1):
        assert not list(check.iter_errors(rec)), (i, [e.message for e in check.iter_errors(rec)])


def test_handmade_episodes_replay_build_and_validate(tmp_path):
    """Three episodes written by hand (two scenes of no AI2-THOR name, task types and a split of
    their own) go through replay, build and validate with every answer re-derived."""
    from qagen.corpus.build import build
    from qagen.plumbing.fileio import read_json
    from qagen.release.validate import validate
    from replay import run_replay

    spec = f"plain:{HANDMADE}"
    replay = tmp_path / "replay"
    run_replay(["train", "test"], replay, source=spec, backend="geometry", workers=1, progress=False)
    m = build(replay, tmp_path / "corpus", source=spec, workers=1, progress=False)
    assert list(m["splits"]) == ["train", "test", "ood"]
    assert m["inputs"]["alfred"] == {HANDMADE.name: PlainSource(HANDMADE).checksums()[HANDMADE.name]}
    assert m["excluded"] == []
    for split, episodes in (("train", 2), ("test", 1)):
        s = m["splits"][split]
        assert s["episodes"] == episodes
        # object questions too: the replay saw what the poses put in view
        assert s["counts"]["object_yes_no"] > 0 and s["counts"]["simple_action_yes_no"] > 0
    report = validate(tmp_path / "corpus", alfred=spec, replay=replay)
    assert report.ok, report.text()
    assert report.checked["rederived_rows"] == m["splits"]["train"]["rows"] + m["splits"]["test"]["rows"]
    scenes = read_json(replay / "manifest.json")["splits"]
    assert scenes["train"]["ok"] == 2 and scenes["test"]["ok"] == 1
    # the scenes' names tell no room type: the manifest records the source's, for the audit
    assert m["rooms"] == {"MyKitchen_1": 0, "MyKitchen_2": 0}
    pytest.importorskip("sklearn")
    from qagen.release.audit import audit

    result = audit(tmp_path / "corpus", eval_splits=["test"])
    room = result["qtypes"]["object_yes_no"]["splits"]["test"]["context"]["accuracy"]["room_majority"]
    assert room is not None  # the room baselines ran on the source's room types


def test_a_scene_has_one_room_type():
    from qagen.corpus.build import BuildError, named_rooms

    a, b, c = (parse_plain(r, "x") for r in _lines())
    assert named_rooms([a, b, c]) == {"MyKitchen_1": 0, "MyKitchen_2": 0}
    assert named_rooms([parse_plain(_lines()[0] | {"scene": "FloorPlan1"}, "x")]) == {}
    with pytest.raises(BuildError, match="scene MyKitchen_1: episode mykitchen1_mug_sink is of room type 0"):
        named_rooms([a, parse_plain(_lines()[2] | {"room_type": 2, "episode_id": "a_first"}, "x")])


def test_the_source_names_splits_rooms_and_layouts():
    src = open_source(f"plain:{HANDMADE}")
    assert isinstance(src, EpisodeSource) and src.name == "plain"
    assert src.splits() == ("train", "test")
    eps = list(src.episodes("train"))
    assert [e.episode_id for e in eps] == ["mykitchen1_mug_sink", "mykitchen2_apple_fridge"]
    assert {e.room for e in eps} == {0} and eps[1].task_type == "store_in_fridge"
    (test,) = src.episodes("test")
    # the test episode gives no layout of its own: its scene's other line does
    assert src.scene_layout(test.scene) == src.scene_layout(eps[0].scene)
    assert "SinkBasin" in src.scene_layout(test.scene).object_types
    assert src.scene_layout("Nowhere").object_types == ()
    assert [e.episode_id for part in range(2) for e in src.episodes("train", part, 2)] == \
        [e.episode_id for e in eps]


def test_an_episode_reads_back_byte_for_byte():
    episodes = list(PlainSource(HANDMADE).episodes("train"))
    assert episodes
    for ep in episodes:
        line = plain_record(ep)
        assert parse_plain(orjson.dumps(line), "x").to_json() == ep.to_json()
        assert parse_plain(line, "x").qa_view().to_json() == ep.qa_view().to_json()


def test_room_type_is_kept_only_where_the_scene_does_not_tell_it():
    rec = _lines()[0]
    assert b'"room_type":0' in parse_plain(rec, "x").to_json()
    floorplan = rec | {"scene": "FloorPlan212", "room_type": 2}
    ep = parse_plain(floorplan, "x")
    assert ep.room_type is msgspec.UNSET and ep.room == 2 and b"room_type" not in ep.to_json()
    assert parse_plain(floorplan | {"room_type": 3}, "x").room == 3  # the source's word wins
    assert parse_plain({k: v for k, v in floorplan.items() if k != "room_type"}, "x").room == 2


@pytest.mark.parametrize("change, field, words", [
    ({"room_type": None}, "room_type", "no FloorPlanN"),
    ({"split": "ood"}, "split", "the corpus's own"),
    ({"episode_id": "a/b"}, "episode_id", "letters, digits"),
    ({"steps": []}, "steps", "empty"),
    ({"colour": "red"}, "colour", "unknown field"),
    ({"init_pose": {"x": 0, "y": 0, "z": 0, "rotation": 0}}, "init_pose.horizon", "missing"),
    ({"openable_poses": {"Fridge|+01.00|+00.00|+01.20": [1.0, 2.0]}}, "openable_poses.Fridge",
     "expected x, z"),
])
def test_a_broken_line_is_quarantined_with_its_field(tmp_path, change, field, words):
    rec = {k: v for k, v in (_lines()[0] | change).items() if v is not None}
    path = tmp_path / "eps.jsonl"
    _write(path, [_lines()[1], rec])
    assert not isinstance(next(PlainSource(path).episodes("train")), Unreadable)
    (got,) = [e for e in PlainSource(path).episodes(rec["split"]) if e.source == f"{path}:2"]
    assert isinstance(got, Unreadable) and got.split == rec["split"]
    assert got.reason.startswith(field) and words in got.reason, got.reason


@pytest.mark.parametrize("edit, field, words", [
    (lambda lows: lows.append({"step": 9, "action": "MoveAhead"}), "low_actions[10].step", "out of order"),
    (lambda lows: lows.__setitem__(2, {"step": 1, "action": "PickupObject"}), "low_actions[2].object_id",
     "missing for an interaction"),
    (lambda lows: lows.__setitem__(0, {"step": 0, "action": "Jump"}), "low_actions[0].action",
     "unknown action"),
    (lambda lows: lows[2].__setitem__("bbox", [1, 2, 3]), "low_actions[2].bbox", "expected x1, y1, x2, y2"),
])
def test_low_action_rules(edit, field, words):
    rec = _lines()[0]
    edit(rec["low_actions"])
    with pytest.raises(EpisodeError) as e:
        parse_plain(rec, "eps.jsonl:1")
    assert e.value.field == field and words in e.value.message, str(e.value)


def test_ingest_quarantines_with_the_line_and_a_line_without_split_stops(tmp_path):
    path = tmp_path / "eps.jsonl"
    bad = _lines()[0] | {"episode_id": "broken", "task_type": ""}
    _write(path, [*_lines(), bad])
    ingest(f"plain:{path}", ["train"], tmp_path / "work", progress=False)
    rows = {r.episode_id: r for r in read_episodes(tmp_path / "work", "train")}
    assert rows["broken"].status == "quarantined" and rows["broken"].source == f"{path}:4"
    assert rows["broken"].reason.startswith("task_type")
    assert rows["mykitchen1_mug_sink"].status == "ok"
    path.write_bytes(path.read_bytes() + b'{"episode_id": "x"}\n')
    with pytest.raises(DataError, match=r"eps\.jsonl:5: split"):
        PlainSource(path).splits()


def test_two_lines_of_a_scene_with_different_layouts_are_refused(tmp_path):
    a, b, c = _lines()
    path = tmp_path / "eps.jsonl"
    _write(path, [a, b, c | {"scene_objects": ["Mug"]}])
    with pytest.raises(DataError, match=r"eps\.jsonl:3: .*MyKitchen_1 differ from those of .*eps\.jsonl:1"):
        PlainSource(path).scene_layout("MyKitchen_1")


def test_sources_by_name_or_path(tmp_path):
    assert isinstance(open_source(HANDMADE), PlainSource)
    assert isinstance(open_source(str(HANDMADE)), PlainSource)
    alfred = tmp_path / "alfred"
    (alfred / "data" / "json_2.1.0").mkdir(parents=True)
    assert isinstance(open_source(f"alfred:{alfred}"), AlfredSource)
    assert isinstance(open_source(alfred), AlfredSource)
    src = open_source(f"plain:{HANDMADE}")
    assert open_source(src) is src and open_source(src.spec).files == src.files
    with pytest.raises(UsageError, match="unknown source 'teach'"):
        open_source("teach:/data")


def test_export_cli_writes_the_same_episodes_and_gzip_is_deterministic(tmp_path):
    out = tmp_path / "again.jsonl"
    r = CliRunner().invoke(app, ["export-episodes", "--source", f"plain:{HANDMADE}", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert r.output.splitlines() == ["train: 2 episodes", "test: 1 episodes", f"wrote {out}"]
    again, first = PlainSource(out), PlainSource(HANDMADE)
    for split in first.splits():
        assert [e.to_json() for e in again.episodes(split)] == [e.to_json() for e in first.episodes(split)]
    r = CliRunner().invoke(app, ["export-episodes", "--source", f"plain:{HANDMADE}", "--out", str(out)])
    assert r.exit_code == 2 and "--force" in r.output
    gz1, gz2 = tmp_path / "a.jsonl.gz", tmp_path / "b.jsonl.gz"
    export_episodes(f"plain:{HANDMADE}", gz1, splits="test")
    export_episodes(f"plain:{HANDMADE}", gz2, splits=["test"])
    assert gz1.read_bytes() == gz2.read_bytes()
    assert gzip.decompress(gz1.read_bytes()).count(b"\n") == 1
    assert [e.episode_id for e in PlainSource(gz1).episodes("test")] == ["mykitchen1_apple_sink"]


def test_the_commands_take_the_source_splits_and_name_a_missing_file(tmp_path):
    from replay.cli import app as replay_app

    r = CliRunner().invoke(replay_app, ["--source", f"plain:{HANDMADE}", "--splits", "valid_seen",
                                        "--out", str(tmp_path / "r")])
    assert r.exit_code == 2 and "expected some of train, test" in r.output, r.output
    r = CliRunner().invoke(app, ["build", "--source", f"plain:{tmp_path / 'none.jsonl'}", "--replay",
                                 str(tmp_path), "--out", str(tmp_path / "c")])
    assert r.exit_code == 1 and f"--source {tmp_path / 'none.jsonl'}: no such file or folder" in r.output
    r = CliRunner().invoke(app, ["build", "--source", "x", "--alfred", "y", "--replay", str(tmp_path),
                                 "--out", str(tmp_path / "c")])
    assert r.exit_code == 2 and "pass one of them" in r.output
