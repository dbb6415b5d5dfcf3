"""A fake AI2-THOR 2.1.0 Unity player: a process that speaks the player's HTTP protocol.

The real ``ai2thor.controller.Controller`` starts it as its ``local_executable_path`` (through a
small executable wrapper, see :func:`write_player`), exactly as it would start Unity: with
``AI2THOR_HOST``/``AI2THOR_PORT``/``AI2THOR_CLIENT_TOKEN`` in its environment. It POSTs the metadata
of each event to ``/train`` and gets the next action back; the world is ``FakeController``'s.

``$QAGEN_FAKE_UNITY`` names a JSON file: ``faults`` (see ``FakeController``; ``crash`` ends this
process, ``hang`` blocks it), ``fired_dir`` (fault counts shared by every player of a test) and
``pid_dir`` (each player writes its pid there, so a test can check that none outlives a run).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def serve(world, host: str, port: int, token: str) -> None:
    seq, meta = 0, world.reset("boot").metadata
    while True:
        agent = dict(
            meta,
            screenWidth=300,
            screenHeight=300,
            thirdPartyCameras=None,
            colors=[],
            colorBounds=[],
            errorCode="" if meta["lastActionSuccess"] else "Failed",
        )
        payload = json.dumps({"sequenceId": seq, "agents": [agent], "activeAgentId": 0})
        body = urllib.parse.urlencode({"metadata": payload, "token": token}).encode()
        try:
            with urllib.request.urlopen(f"http://{host}:{port}/train", body) as r:
                action = json.loads(r.read())
        except OSError:  # the controller is gone; like a wedged Unity player, do not go away by itself
            _wait_for_a_signal()
        seq = action.get("sequenceId", seq)
        if not action.get("action"):
            # controller.stop() sends {}, then SIGTERMs the player. Like Unity, do not go away by
            # yourself: the player that returned here exited before the SIGTERM came whenever
            # stop()'s thread lost the race to it, and was then gone without being marked stopped.
            _wait_for_a_signal()
        meta = answer(world, action)


def _wait_for_a_signal() -> None:
    while True:
        time.sleep(3600)


def answer(world, action: dict) -> dict:
    """The metadata a player sends back for one action of the 2.1.0 controller."""
    if action["action"] == "Reset":
        return world.reset(action["sceneName"]).metadata
    a = {k: v for k, v in action.items() if k != "sequenceId"}
    if isinstance(a.get("rotation"), dict):  # the 2.1.0 controller turns a scalar rotation into {"y": r}
        a["rotation"] = a["rotation"]["y"]
    return world.step(a).metadata


def main() -> None:
    sys.path.insert(0, str(REPO))
    from tests.replay.thor_fakes import VISIBLE, FakeController, Fired

    cfg = json.loads(Path(os.environ["QAGEN_FAKE_UNITY"]).read_text())
    if cfg.get("pid_dir"):
        # <pid> holds the parent's pid; <pid>.stopped appears when 2.1.0's stop() ends the player
        # (SIGTERM), never when it is killed (SIGKILL: a timeout, or the death of its parent).
        pids = Path(cfg["pid_dir"])
        pids.mkdir(parents=True, exist_ok=True)

        def stopped(signum, frame):
            (pids / f"{os.getpid()}.stopped").write_text("stopped")
            os._exit(0)

        signal.signal(signal.SIGTERM, stopped)
        # written whole (a test reads it as soon as it appears) once the handler is set
        tmp = pids / f".{os.getpid()}.tmp"
        tmp.write_text(str(os.getppid()))
        tmp.replace(pids / str(os.getpid()))
    world = FakeController(VISIBLE, faults=cfg.get("faults"), fired=Fired(cfg.get("fired_dir")))
    world.hang_s = 3600.0  # a hang blocks this process until it is killed
    env = os.environ
    serve(world, env["AI2THOR_HOST"], int(env["AI2THOR_PORT"]), env["AI2THOR_CLIENT_TOKEN"])


def write_player(folder: Path, config: dict) -> tuple[Path, Path]:
    """An executable that starts this fake player, and its config file; returns (executable, config)."""
    folder.mkdir(parents=True, exist_ok=True)
    cfg = folder / "fake_unity.json"
    cfg.write_text(json.dumps(config))
    exe = folder / "thor-fake-Linux64"
    exe.write_text(
        f"#!{sys.executable}\nimport runpy\nrunpy.run_path({str(Path(__file__))!r}, run_name='__main__')\n"
    )
    exe.chmod(0o755)
    return exe, cfg


def alive(pid: int) -> bool:
    """True while the process exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != "Z"


if __name__ == "__main__":
    main()
