"""The thor backend through a whole run: the REAL ai2thor 2.1.0 controller starting a fake Unity
player process (tests/replay/fake_unity.py), per worker, locally and on a local Ray.

Checks the simulator's lifecycle (one player per worker, reused; none outlives the run), each
failure of a player (crash, hang, a failed restore call, a diverged GotoLocation) quarantined or
retried, and that a run killed midway resumes to the tables of an uninterrupted one.
"""

from __future__ import annotations

import importlib.metadata
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import orjson
import pyarrow.parquet as pq
import pytest

from replay import run_replay
from replay.run import parts_dir, scenes_path
from tests.replay.fake_unity import alive, write_player
from tests.replay.handmade import write_tree
from tests.replay.thor_fakes import episode_dict

pytest.importorskip("ai2thor.controller", reason="needs the thor extra (ai2thor 2.1.0)")
if importlib.metadata.version("ai2thor") != "2.1.0":
    pytest.skip("needs ai2thor 2.1.0", allow_module_level=True)

IDS = [f"trial_T20200101_000000_00000{i}" for i in range(1, 5)]
TABLES = ("states/valid_seen.parquet", "scenes/valid_seen.parquet", "manifest.json")


@pytest.fixture()
def world(tmp_path, monkeypatch):
    """An ALFRED tree of 4 episodes and a fake player; ``world(faults)`` returns the backend options."""
    tree = write_tree(
        tmp_path / "alfred", {"valid_seen": {f"task/{i}": episode_dict(task_id=i) for i in IDS}}
    )
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "xdpyinfo").write_text("#!/bin/sh\nexit 0\n")  # 2.1.0 checks the display with it
    (bin_dir / "xdpyinfo").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    token = Path.home() / ".ray" / "auth_token"
    if token.exists():
        # Ray's driver keeps the token of its first start in this process (~/.ray/auth_token,
        # which a bare ray.init makes); a local Ray started again under another HOME has its
        # server look for the token there and die, and ray.init time out. (Without this, the
        # Ray test below timed out in every run of the suite, after the build's Ray test.)
        monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(token))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))  # the start lock lives in ~/.ai2thor
    monkeypatch.delenv("DISPLAY", raising=False)
    pids = tmp_path / "pids"

    def make(faults=(), timeout=2.0):
        exe, cfg = write_player(
            tmp_path / "player",
            {"faults": list(faults), "fired_dir": str(tmp_path / "fired"), "pid_dir": str(pids)},
        )
        monkeypatch.setenv("QAGEN_FAKE_UNITY", str(cfg))
        return {"local_executable_path": str(exe), "timeout": timeout}

    make.tree, make.pids = tree, pids
    return make


def _players(pids) -> list[int]:
    return [int(p.name) for p in pids.iterdir() if p.name.isdigit()] if pids.exists() else []


def _stopped(pids) -> list[int]:
    """Players that were stopped cleanly (2.1.0's stop), not killed."""
    return [p for p in _players(pids) if (pids / f"{p}.stopped").exists()]


def _none_alive(pids, wait=15.0) -> bool:
    end = time.monotonic() + wait
    while any(alive(p) for p in _players(pids)):
        if time.monotonic() > end:
            return False
        time.sleep(0.1)
    return True


def _scenes(out):
    return {r["episode_id"]: r for r in pq.read_table(scenes_path(out, "valid_seen")).to_pylist()}


def _run(world, out, opts, **kw):
    kw = {"workers": 1, "progress": False, **kw}
    return run_replay(["valid_seen"], out, alfred=world.tree, backend="thor", backend_opts=opts, **kw)


def test_one_player_per_worker_reused_and_none_outlives_the_run(world, tmp_path):
    one = _run(world, tmp_path / "one", world())
    assert one["splits"]["valid_seen"] == {"episodes": 4, "ok": 4, "quarantined": 0, "states": 36}
    assert len(_players(world.pids)) == 1  # one player for the four episodes
    assert _none_alive(world.pids, wait=0)
    assert one["thor"] == {
        "ai2thor": "2.1.0",
        "build": "thor-201909061227-Linux64",
        "cleared_env": {},
        "timeout_s": 2.0,
        "visibility_distance": 1.5,
    }
    for p in world.pids.iterdir():
        p.unlink()
    _run(world, tmp_path / "two", world(), workers=2)
    assert 1 <= len(_players(world.pids)) <= 2
    assert _none_alive(world.pids)
    assert _stopped(world.pids) == _players(world.pids)  # closed as the pool workers left, not killed
    for name in TABLES[:2]:
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes(), name
    assert not (tmp_path / "two" / "parts" / "valid_seen").exists()


def test_no_player_outlives_a_run_on_a_local_ray(world, tmp_path):
    pytest.importorskip("ray")
    m = _run(world, tmp_path / "ray", world(), workers=2, executor="ray")
    assert m["splits"]["valid_seen"]["ok"] == 4
    assert 1 <= len(_players(world.pids)) <= 2
    assert _none_alive(world.pids)


def test_a_crashed_player_is_restarted_and_the_episode_retried(world, tmp_path):
    m = _run(world, tmp_path / "r", world([{"action": "RotateRight", "kind": "crash", "times": 1}]))
    assert m["splits"]["valid_seen"]["ok"] == 4
    assert len(_players(world.pids)) == 2 and _none_alive(world.pids)


def test_a_player_crashing_twice_quarantines_only_that_episode(world, tmp_path):
    m = _run(world, tmp_path / "r", world([{"action": "RotateRight", "kind": "crash", "times": 2}]))
    sc = _scenes(tmp_path / "r")
    assert m["splits"]["valid_seen"]["ok"] == 3
    bad = sc[IDS[0]]
    assert bad["status"] == "quarantined"
    assert bad["reason"].startswith(
        "replay: simulator: plan.low_actions[2]: RotateRight: the Unity player exited"
    )
    assert "first try: plan.low_actions[2]" in bad["reason"]
    assert len(_players(world.pids)) == 3 and _none_alive(world.pids)


def test_a_hung_player_is_killed_and_the_episode_retried(world, tmp_path):
    m = _run(
        world, tmp_path / "r", world([{"action": "PickupObject", "kind": "hang", "times": 1}], timeout=1.0)
    )
    assert m["splits"]["valid_seen"]["ok"] == 4
    assert len(_players(world.pids)) == 2 and _none_alive(world.pids)


def test_restore_failure_and_divergence_are_quarantined_per_episode(world, tmp_path):
    faults = [
        {"action": "SetObjectPoses", "kind": "fail", "times": 1},
        {"action": "MoveAhead", "kind": "still", "times": 1},
    ]
    m = _run(world, tmp_path / "r", world(faults))
    sc = _scenes(tmp_path / "r")
    assert m["splits"]["valid_seen"] == {"episodes": 4, "ok": 2, "quarantined": 2, "states": 18}
    assert sc[IDS[0]]["reason"] == (
        "replay: scene.object_poses: SetObjectPoses failed in AI2-THOR: SetObjectPoses failed (fault)"
    )
    assert sc[IDS[1]]["reason"].startswith(
        "replay: plan.high_pddl[0]: GotoLocation diverged after plan.low_actions[2]"
    )


def test_a_killed_run_resumes_to_the_tables_of_an_uninterrupted_one(world, tmp_path):
    opts = world([{"action": "PutObject", "kind": "slow"}])
    full = tmp_path / "full"
    _run(world, full, opts)
    for p in world.pids.iterdir():
        p.unlink()
    out = tmp_path / "killed"
    code = (
        "from replay import run_replay; "
        f"run_replay(['valid_seen'], {str(out)!r}, alfred={str(world.tree)!r}, "
        f"backend='thor', workers=1, progress=False, backend_opts={opts!r})"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], env=os.environ.copy())
    parts = parts_dir(out, "valid_seen")
    _wait_for_episodes(proc, out, 2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert _none_alive(world.pids) and not _stopped(world.pids)  # killed by its death signal
    assert not (out / "states").exists()
    done = len(list(parts.glob("*.json")))
    m = _run(world, out, opts)
    assert m["this_run"]["valid_seen"] == {"replayed": 4 - done, "reused": done}
    for name in TABLES:
        assert (out / name).read_bytes() == (full / name).read_bytes(), name
    assert not parts.exists()


def _start_run(world, out, opts, workers):
    code = (
        "from replay import run_replay; "
        f"run_replay(['valid_seen'], {str(out)!r}, alfred={str(world.tree)!r}, "
        f"backend='thor', workers={workers}, progress=False, backend_opts={opts!r})"
    )
    return subprocess.Popen([sys.executable, "-c", code], env=os.environ.copy(), stderr=subprocess.PIPE)


def _wait_for_episodes(proc, out, n):
    """Until the run has finished ``n`` episodes (so its players are up and in use)."""
    parts = parts_dir(out, "valid_seen")
    end = time.monotonic() + 60
    while not (parts.exists() and len(list(parts.glob("*.json"))) >= n):
        assert proc.poll() is None and time.monotonic() < end, "the run ended before it could be stopped"
        time.sleep(0.02)


def test_sigterm_to_the_run_closes_its_player_cleanly(world, tmp_path):
    proc = _start_run(world, tmp_path / "r", world([{"action": "PutObject", "kind": "slow"}]), workers=1)
    _wait_for_episodes(proc, tmp_path / "r", 1)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(30) == 128 + signal.SIGTERM
    assert _none_alive(world.pids) and _stopped(world.pids) == _players(world.pids)


def test_sigterm_to_a_pool_worker_closes_its_player_cleanly(world, tmp_path):
    proc = _start_run(world, tmp_path / "r", world([{"action": "PutObject", "kind": "slow"}]), workers=2)
    _wait_for_episodes(proc, tmp_path / "r", 1)
    player = _players(world.pids)[0]
    worker = int((world.pids / str(player)).read_text())
    assert worker != proc.pid
    os.kill(worker, signal.SIGTERM)
    proc.wait(60)  # the pool is broken now; how the parent reports that is the executor's business
    assert _none_alive(world.pids)
    assert player in _stopped(world.pids)


def test_cli_thor_with_timeout_and_a_cleared_visibility_override(world, tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from replay.cli import app

    opts = world()
    monkeypatch.setenv("AI2THOR_VISIBILITY_DISTANCE", "3")  # would change every step's visibility
    out = tmp_path / "cli"
    args = [
        "--splits",
        "valid_seen",
        "--out",
        str(out),
        "--alfred",
        str(world.tree),
        "--backend",
        "thor",
        "--local-executable-path",
        opts["local_executable_path"],
        "--timeout",
        "1.5",
        "--workers",
        "1",
    ]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    assert "valid_seen: 4 ok, 0 quarantined, 36 states" in r.output
    m = orjson.loads((out / "manifest.json").read_bytes())
    assert m["thor"]["timeout_s"] == 1.5 and m["thor"]["visibility_distance"] == 1.5
    assert m["thor"]["cleared_env"] == {"AI2THOR_VISIBILITY_DISTANCE": "3"}
    assert os.environ["AI2THOR_VISIBILITY_DISTANCE"] == "3"  # given back after the run
    assert _none_alive(world.pids)
