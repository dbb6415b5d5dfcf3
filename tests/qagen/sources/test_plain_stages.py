"""A plain source is first-class to the last stage: `replay` names why each episode was
quarantined and where its line is, `replay report` and `qagen show` run on a plain replay (with and
without the source at hand), a line that is not JSON says so with its place, and the format's doc
marks required exactly the fields the schema requires."""

from __future__ import annotations

import re
from pathlib import Path

import orjson
import pytest
from typer.testing import CliRunner

from qagen.plumbing.errors import DataError
from qagen.release.validate import load_schema
from qagen.sources.episode import INTERACT_ACTIONS
from qagen.sources.plain import PlainSource
from replay.cli import app as replay_app
from replay.quarantine import reason_kind, summary

from ...conftest import FIXTURES

HANDMADE = FIXTURES / "plain_episodes.jsonl"
DOC = Path(__file__).resolve().parents[3] / "docs" / "episodes-format.md"


def _lines() -> list[dict]:
    return [orjson.loads(line) for line in HANDMADE.read_bytes().splitlines()]


def _write(path: Path, records: list[dict]) -> Path:
    path.write_bytes(b"".join(orjson.dumps(r) + b"\n" for r in records))
    return path


@pytest.fixture(scope="module")
def plain(tmp_path_factory) -> dict[str, Path]:
    """The hand-made episodes replayed (geometry) and built: the folders the commands read."""
    from qagen.corpus.build import build
    from replay import run_replay

    d = tmp_path_factory.mktemp("plain")
    spec = f"plain:{HANDMADE}"
    run_replay(["train", "test"], d / "replay", source=spec, backend="geometry", workers=1, progress=False)
    build(d / "replay", d / "corpus", source=spec, workers=1, progress=False)
    return {"replay": d / "replay", "corpus": d / "corpus", "root": d}


# -- the doc's table and the schema ------------------------------------------------------------

def _doc_fields() -> dict[str, str]:
    """field → the doc table's `required` cell, for every field its first column names."""
    out = {}
    for line in DOC.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[1] in ("yes", "no"):
            for name in re.findall(r"`([a-z_]+)`", cells[0]):
                out[name] = cells[1]
    return out


def test_the_docs_required_fields_are_the_schemas():
    schema = load_schema("episode.schema.json")
    fields = _doc_fields()
    assert len(fields) > 0
    assert {f for f, req in fields.items() if req == "yes"} == set(schema["required"])
    assert set(fields) == set(schema["properties"])  # every field of the format is in the table


# -- a line that is not JSON -------------------------------------------------------------------

def test_a_line_that_is_not_json_says_so_with_its_place(tmp_path):
    good = orjson.dumps(_lines()[0])
    path = tmp_path / "eps.jsonl"
    path.write_bytes(good + b"\n" + good[:-1] + b"\n")  # the second line lost its closing brace
    with pytest.raises(DataError) as e:
        PlainSource(path).splits()
    assert str(e.value).startswith(f"{path}:2: not JSON (")
    assert "split" not in str(e.value).split("(")[0]
    # a line that is JSON but names no split is still a split problem
    path.write_bytes(good + b"\n" + b'{"episode_id": "x"}\n')
    with pytest.raises(DataError, match=rf"^{re.escape(str(path))}:2: split: "):
        PlainSource(path).splits()


def test_replay_stops_on_a_line_that_is_not_json(tmp_path):
    path = tmp_path / "eps.jsonl"
    path.write_bytes(orjson.dumps(_lines()[0]) + b"\n{not json\n")
    r = CliRunner().invoke(replay_app, ["--source", f"plain:{path}", "--splits", "train",
                                        "--out", str(tmp_path / "replay"), "--workers", "1", "--quiet"])
    assert r.exit_code == 1, r.output
    assert r.output.startswith(f"replay: error: {path}:2: not JSON ("), r.output


# -- quarantine on the console -----------------------------------------------------------------

def test_replay_prints_a_count_per_reason_and_the_first_lines(tmp_path):
    a, b, c = _lines()
    broken = [a | {"episode_id": "b1", "task_type": ""}, a | {"episode_id": "b2", "task_type": "x y"},
              a | {"episode_id": "b3", "steps": []}, a | {"episode_id": "b4", "colour": "red"}]
    path = _write(tmp_path / "eps.jsonl", [a, b, c, *broken])
    out = tmp_path / "replay"
    r = CliRunner().invoke(replay_app, ["--source", f"plain:{path}", "--splits", "train,test",
                                        "--out", str(out), "--workers", "1", "--quiet"])
    assert r.exit_code == 0, r.output
    assert r.output.splitlines()[:9] == [
        "train: 2 ok, 4 quarantined, 24 states (2 replayed, 0 reused) — backend geometry",
        "  2 × ingest: task_type",
        "  1 × ingest: colour",
        "  1 × ingest: steps",
        f"  {path}:4: ingest: task_type: '': use letters, digits and _ . - only",
        f"  {path}:5: ingest: task_type: 'x y': use letters, digits and _ . - only",
        f"  {path}:6: ingest: steps: empty",
        f"  … and 1 more (every reason: column reason of {out}/scenes/train.parquet)",
        "test: 1 ok, 0 quarantined, 11 states (1 replayed, 0 reused) — backend geometry",
    ], r.output


def test_the_summary_counts_by_stage_and_field():
    assert reason_kind("ingest: low_actions[2].bbox: 3 numbers, expected x1, y1, x2, y2") \
        == "ingest: low_actions[2].bbox"
    assert reason_kind("replay: 3 states for 4 low actions") == "replay: 3 states for 4 low actions"
    items = [("f:1", "ingest: steps: empty"), ("f:2", "replay: boom"), ("f:3", "ingest: steps: empty")]
    assert summary(items, first=2) == ["2 × ingest: steps", "1 × replay: boom", "f:1: ingest: steps: empty",
                                       "f:2: replay: boom", "… and 1 more"]
    assert summary([]) == []


# -- replay report -----------------------------------------------------------------------------

def _interactions(split: str) -> int:
    return sum(a["action"] in INTERACT_ACTIONS
               for d in _lines() if d["split"] == split for a in d["low_actions"])


def test_replay_report_runs_on_a_plain_replay(plain, monkeypatch):
    # ALFRED at its default location knows none of these scenes: it must not be read for them
    monkeypatch.delenv("ALFRED_DATA", raising=False)
    replay = plain["replay"]
    r = CliRunner().invoke(replay_app, ["report", str(replay)])
    assert r.exit_code == 0, r.output
    rep = orjson.loads((replay / "report.json").read_bytes())
    assert sorted(rep["splits"]) == ["test", "train"] and "containment" not in rep
    for split, episodes in (("train", 2), ("test", 1)):
        m = rep["splits"][split]["geometry"]
        assert (m["episodes"], m["quarantined"]) == (episodes, 0)
        assert m["interactions"] == _interactions(split) > 0
        # the hand-made plan steps record no ALFRED location: n/a, not a crash or a failure
        assert m["goto_steps"] == 0 and m["goto_pose"] is None and m["passes"]["goto_pose"] is None
        assert m["receptacles"] == 0  # no source named: no layout to check against
    seen = rep["splits"]["train"]["geometry"]["target_visible"]
    assert f"| train | geometry | 2 | 0 | n/a | {100 * seen:.2f} % |" in r.output


def test_replay_report_reads_the_plain_sources_layouts(plain):
    r = CliRunner().invoke(replay_app, ["report", str(plain["replay"]), "--source", f"plain:{HANDMADE}"])
    assert r.exit_code == 0, r.output
    rep = orjson.loads((plain["replay"] / "report.json").read_bytes())
    openable = {d["scene"]: len(d.get("openable_poses", {})) for d in _lines() if d["split"] == "train"}
    assert sum(openable.values()) > 0
    # one receptacle view per openable pose of each replayed scene
    assert rep["splits"]["train"]["geometry"]["receptacles"] == sum(openable.values())
    assert "containment" in rep
    r = CliRunner().invoke(replay_app, ["report", str(plain["replay"]), "--source", "plain:/no/such.jsonl"])
    assert r.exit_code == 1 and "/no/such.jsonl: no such file or folder" in r.output


# -- qagen show --------------------------------------------------------------------------------

def test_qagen_show_runs_on_a_plain_replay(plain, monkeypatch):
    pytest.importorskip("matplotlib")
    from qagen.cli import app
    from qagen.release.stats import read_split

    monkeypatch.delenv("ALFRED_DATA", raising=False)
    eid = "mykitchen1_mug_sink"
    out = plain["root"] / "show"
    folders = ["--release", str(plain["corpus"]), "--replay", str(plain["replay"]), "--out", str(out)]
    r = CliRunner().invoke(app, ["show", eid, *folders])
    assert r.exit_code == 0, r.output
    page = (out / eid / "index.html").read_text()
    assert (out / eid / "map.png").is_file() and (out / eid / "fidelity.png").is_file()
    t = read_split(plain["corpus"], "train", ["question_id", "episode_id"])
    qids = [q for q, e in zip(t.column("question_id").to_pylist(), t.column("episode_id").to_pylist(),
                              strict=True) if e == eid]
    assert len(qids) > 0 and all(f'data-qid="{q}"' in page for q in qids)
    r = CliRunner().invoke(app, ["show", "--sample", "3", *folders, "--source", f"plain:{HANDMADE}",
                                 "--no-progress"])
    assert r.exit_code == 0, r.output
    # the source's own splits too (test is no ALFRED split)
    shown = sorted(p.parent.name for p in out.glob("*/index.html"))
    assert shown == sorted(d["episode_id"] for d in _lines())


def test_show_takes_the_recorded_masks_from_a_plain_source(plain, tmp_path):
    from qagen.show.viewer import Sources

    a, b, c = _lines()
    k = next(i for i, la in enumerate(a["low_actions"]) if la["action"] == "PickupObject")
    a["low_actions"][k]["mask"] = [[1000, 20], [1300, 20]]
    path = _write(tmp_path / "eps.jsonl", [a, b, c])
    inp = Sources(plain["corpus"], plain["replay"], source=f"plain:{path}").load("train", [a["episode_id"]])
    assert inp[a["episode_id"]].masks == {k: [[1000, 20], [1300, 20]]}
    assert inp[a["episode_id"]].grid.shape == (0, 2)  # a plain line records no floor grid
