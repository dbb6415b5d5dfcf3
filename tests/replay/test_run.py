"""The replay stage end to end on a hand-made ALFRED tree: tables, quarantine, reruns, Ray, CLI."""

from __future__ import annotations

import copy

import jsonschema
import orjson
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from replay import run_replay
from replay.backends import get_backend, resolve
from replay.base import BackendUnavailable
from replay.cli import app
from replay.run import scenes_path, states_path
from replay.tables import json_schema

from .handmade import APPLE, COUNTER, fetch_apple, low, trajectory, write_tree

GOOD = "look/trial_T0000_hand_000001"


def _tree(tmp_path):
    good = trajectory(fetch_apple(), task_id="trial_T0000_hand_000001")
    second = trajectory([low("RotateRight", 0), low("MoveAhead", 0)], task_id="trial_T0000_hand_000002")
    missing = copy.deepcopy(second)
    missing["task_id"] = "trial_T0000_hand_000003"
    del missing["scene"]["init_action"]["horizon"]
    cannot = trajectory([low("PutObject", 0, APPLE, COUNTER)], task_id="trial_T0000_hand_000004")
    no_plan = copy.deepcopy(second)
    no_plan["task_id"] = "trial_T0000_hand_000009"
    del no_plan["plan"]
    return write_tree(
        tmp_path / "alfred",
        {
            "valid_seen": {
                GOOD: good,
                "look/trial_T0000_hand_000002": second,
                "look/trial_T0000_hand_000003": missing,
                "look/trial_T0000_hand_000004": cannot,
                "look/trial_T0000_hand_000005": orjson.dumps(second)[:200],  # truncated
            },
            "tests_seen": {"trial_T0000_hand_000009": no_plan},
        },
    )


@pytest.fixture()
def tree(tmp_path):
    return _tree(tmp_path)


def _scenes(out, split):
    return {r["episode_id"]: r for r in pq.read_table(scenes_path(out, split)).to_pylist()}


def test_tables_quarantine_and_schemas(tree, tmp_path):
    out = tmp_path / "replay"
    m = run_replay(
        ["valid_seen", "tests_seen"], out, alfred=tree, backend="geometry", workers=1, progress=False
    )
    sc = _scenes(out, "valid_seen")
    assert sc["trial_T0000_hand_000001"]["status"] == "ok"
    assert sc["trial_T0000_hand_000002"]["status"] == "ok"
    assert "scene.init_action.horizon" in sc["trial_T0000_hand_000003"]["reason"]
    assert "empty hands" in sc["trial_T0000_hand_000004"]["reason"]
    assert "invalid JSON" in sc["look/trial_T0000_hand_000005".rsplit("/", 1)[-1]]["reason"]
    assert all(r["backend"] == "geometry" for r in sc.values())
    test = _scenes(out, "tests_seen")["trial_T0000_hand_000009"]
    assert test["status"] == "quarantined" and "plan" in test["reason"]
    assert m["splits"]["valid_seen"] == {"episodes": 5, "ok": 2, "quarantined": 3, "states": 8 + 3}
    assert m["backend"] == {"valid_seen": "geometry", "tests_seen": "geometry"}
    assert m["inputs"]

    states = pq.read_table(states_path(out, "valid_seen")).to_pylist()
    assert [(r["episode_id"][-1], r["state_idx"]) for r in states] == [("1", k) for k in range(8)] + [
        ("2", k) for k in range(3)
    ]
    assert states[7]["action"] == "End" and "Apple" in states[2]["visible_types"]
    st_schema, sc_schema = json_schema("states"), json_schema("scenes")
    for r in states:
        jsonschema.validate(r, st_schema)
    for r in list(sc.values()) + [test]:
        jsonschema.validate(r, sc_schema)
    assert not list(out.rglob("*.tmp")) and not list(out.rglob(".*.tmp"))


def test_rerun_reuses_and_is_byte_identical(tree, tmp_path):
    out = tmp_path / "replay"
    first = run_replay(["valid_seen"], out, alfred=tree, backend="geometry", workers=1, progress=False)
    files = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    again = run_replay(["valid_seen"], out, alfred=tree, backend="geometry", workers=1, progress=False)
    assert first["this_run"]["valid_seen"] == {
        "replayed": 3,
        "reused": 0,
    }  # the 2 ok + the one it cannot follow
    assert again["this_run"]["valid_seen"] == {"replayed": 0, "reused": 2}
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == files

    # change one episode: only that one is replayed again
    f = tree / "data/json_2.1.0/valid_seen/look/trial_T0000_hand_000002/traj_data.json"
    t = orjson.loads(f.read_bytes())
    t["plan"]["low_actions"].append(low("MoveAhead", 0))
    f.write_bytes(orjson.dumps(t))
    third = run_replay(["valid_seen"], out, alfred=tree, backend="geometry", workers=1, progress=False)
    assert third["this_run"]["valid_seen"] == {"replayed": 1, "reused": 1}
    assert third["splits"]["valid_seen"]["states"] == 8 + 4

    # a fresh build of the same input writes the same bytes
    fresh = tmp_path / "fresh"
    run_replay(["valid_seen"], fresh, alfred=tree, backend="geometry", workers=1, progress=False)
    for name in ("states/valid_seen.parquet", "scenes/valid_seen.parquet", "manifest.json"):
        assert (fresh / name).read_bytes() == (out / name).read_bytes(), name


def test_failed_write_leaves_the_old_table(tree, tmp_path, monkeypatch):
    out = tmp_path / "replay"
    run_replay(["valid_seen"], out, alfred=tree, backend="geometry", workers=1, progress=False)
    before = states_path(out, "valid_seen").read_bytes()

    def boom(table, where, **kw):
        with open(where, "wb") as fh:
            fh.write(b"PAR1 partial")
        raise OSError("disk full")

    monkeypatch.setattr(pq, "write_table", boom)
    with pytest.raises(OSError, match="disk full"):
        run_replay(
            ["valid_seen"], out, alfred=tree, backend="geometry", workers=1, progress=False, force=True
        )
    assert states_path(out, "valid_seen").read_bytes() == before
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_local_workers_and_ray_give_the_same_tables(tree, tmp_path):
    pytest.importorskip("ray")
    a, b = tmp_path / "local", tmp_path / "ray"
    run_replay(["valid_seen"], a, alfred=tree, backend="geometry", workers=2, progress=False)
    run_replay(["valid_seen"], b, alfred=tree, backend="geometry", workers=1, executor="ray", progress=False)
    for name in ("states/valid_seen.parquet", "scenes/valid_seen.parquet"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_backend_choice(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    assert resolve("auto")[0] == "geometry"
    assert resolve("auto", cache_dir=str(tmp_path))[0] == "cache"
    assert resolve("geometry") == ("geometry", "asked for")
    with pytest.raises(ValueError, match="unknown backend"):
        resolve("unity")
    with pytest.raises(BackendUnavailable, match="thor"):
        get_backend("thor")
    with pytest.raises(BackendUnavailable, match="--cache"):
        get_backend("cache")
    assert get_backend("geometry").name == "geometry"


def test_thor_asked_for_fails_at_once_with_what_is_missing(tree, tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(BackendUnavailable, match="thor backend"):
        run_replay(["valid_seen"], tmp_path / "r", alfred=tree, backend="thor", workers=1, progress=False)
    assert not (tmp_path / "r" / "states").exists()


def test_cli_replay_and_report(tree, tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    out = tmp_path / "replay"
    runner = CliRunner()
    r = runner.invoke(
        app, ["--splits", "valid_seen", "--out", str(out), "--alfred", str(tree), "--workers", "1"]
    )
    assert r.exit_code == 0, r.output
    assert "valid_seen: 2 ok, 3 quarantined" in r.output and "backend geometry" in r.output
    r = runner.invoke(app, ["report", str(out), "--alfred", str(tree)])
    assert r.exit_code == 0, r.output
    assert "| valid_seen | geometry | 5 | 3 |" in r.output
    rep = orjson.loads((out / "report.json").read_bytes())
    vs = rep["splits"]["valid_seen"]["geometry"]
    assert vs["interactions"] == 4 and vs["target_visible"] == 1.0
    assert (out / "report.md").read_text().startswith("# Replay fidelity")


def test_cli_help_and_errors(tmp_path):
    runner = CliRunner()
    r = runner.invoke(app, ["--help"])
    assert r.exit_code == 0 and "Example:" in r.output and "replay --splits" in r.output
    r = runner.invoke(app, ["report", "--help"])
    assert r.exit_code == 0 and "Example:" in r.output and "replay report" in r.output
    r = runner.invoke(app, ["--out", str(tmp_path)])
    assert r.exit_code == 2 and "--splits" in r.output
    r = runner.invoke(app, ["report", str(tmp_path)])
    assert r.exit_code == 2 and "no replay output" in r.output
    r = runner.invoke(app, ["--splits", "valid_seen", "--out", str(tmp_path), "--backend", "unity"])
    assert r.exit_code == 2 and "unknown --backend" in r.output
