"""No worker outlives its parent: real processes are killed (SIGKILL, Ctrl-C) and /proc is read.

The parent is a real ``python`` process (a small script over ``qagen.plumbing.executor.map_items``, the
``replay`` CLI, the ``qagen build`` CLI); its workers are found as its children in /proc.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from qagen.corpus.build import build

from .qagen.qa_synth import write_replay

ROOT = Path(__file__).resolve().parent.parent
# How long a stopped parent and its workers may take to be gone here. The workers below sleep a
# minute an item, so ending within this proves the stop, not the end of the work, and a loaded
# machine does not fail it. The README's "within two seconds" is timed by benchmarks/stop_latency.py.
STOP_BOUND = 20.0
pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process, None once it is gone (or a zombie)."""
    try:
        raw = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    state, ppid = raw.rsplit(")", 1)[1].split()[:2]
    return None if state in ("Z", "X") else (state, int(ppid))


def describe(pids: list[int]) -> list[str]:
    """What a process is and where it waits, for a failure message."""
    out = []
    for p in pids:
        try:
            cmd = Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            wchan = Path(f"/proc/{p}/wchan").read_text()
            status = dict(line.split(":\t", 1) for line in Path(f"/proc/{p}/status").read_text().splitlines()
                          if ":\t" in line)
            state, threads, caught = (status.get(k, "?").strip() for k in ("State", "Threads", "SigCgt"))
            out.append(f"{p} ({cmd.strip()}; state {state}, wchan {wchan}, threads {threads}, "
                       f"SigCgt {caught})")
        except OSError:
            out.append(f"{p} (gone)")
    return out


def children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            st = _stat(int(d.name))
            if st is not None and st[1] == pid:
                out.append(int(d.name))
    return out


def wait_for(cond, timeout: float, step: float = 0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = cond()
        if got:
            return got
        time.sleep(step)
    return cond()


def alive(pids: list[int]) -> list[int]:
    return [p for p in pids if _stat(p) is not None]


def start(args: list[str], cwd: Path, **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    env.pop("DISPLAY", None)
    # Started as from a terminal. A suite run as a background job of a script (`pytest ... &`,
    # `nohup`) has SIGINT ignored, which a child inherits through exec: Python then never turns
    # Ctrl-C into KeyboardInterrupt, and the Ctrl-C tests below failed in every such run (the
    # parent hung, or a build reported its broken pool instead of "interrupted").
    ignored = signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    if ignored:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
    try:
        return subprocess.Popen([sys.executable, *args], cwd=cwd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, start_new_session=True, **kw)
    finally:
        if ignored:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


_STARTED: list[int] = []


@pytest.fixture(autouse=True)
def _reap():
    """A failed test must not leave its workers running: kill what is left of them."""
    yield
    for pid in alive(_STARTED):
        os.kill(pid, signal.SIGKILL)
    _STARTED.clear()


def workers_of(p: subprocess.Popen, n: int = 2, timeout: float = 60) -> list[int]:
    def enough():  # one listing: a second could differ (ingest's workers leave as replay's start)
        kids = children(p.pid)
        return kids if len(kids) >= n else None

    kids = wait_for(enough, timeout)
    _STARTED.extend([p.pid, *(kids or [])])
    err = p.stderr.read() if p.poll() is not None else ""
    assert kids and len(kids) >= n, f"no {n} workers appeared (exit {p.poll()}): {err}"
    return kids


SLOW_MAP = textwrap.dedent("""
    import sys, time
    from qagen.plumbing.executor import map_items

    def slow(x):
        time.sleep(60)
        return x

    if __name__ == "__main__":
        map_items(slow, list(range(8)), workers=2, progress=False)
""")


def _script(tmp_path: Path) -> Path:
    p = tmp_path / "slow_map.py"
    p.write_text(SLOW_MAP)
    return p


@pytest.mark.parametrize("how", ["SIGKILL", "SIGTERM"])
def test_map_items_workers_die_with_a_killed_parent(tmp_path, how):
    p = start([str(_script(tmp_path))], tmp_path)
    kids = workers_of(p)
    os.kill(p.pid, getattr(signal, how))
    p.wait(STOP_BOUND)
    assert wait_for(lambda: not alive(kids), STOP_BOUND), f"workers {alive(kids)} outlived their parent"


SWALLOWING_MAP = textwrap.dedent("""
    import os, time
    from qagen.plumbing.executor import map_items

    def swallows(x):
        # As concurrent.futures' worker does while it sends a result back: every BaseException
        # is caught and the worker goes on to a blocking read (here one that never returns).
        try:
            time.sleep(60)
        except BaseException:
            pass
        r, _w = os.pipe()
        os.read(r, 1)

    if __name__ == "__main__":
        map_items(swallows, list(range(8)), workers=2, progress=False)
""")


def test_a_worker_that_swallows_the_stop_still_dies_with_its_parent(tmp_path):
    script = tmp_path / "swallowing_map.py"
    script.write_text(SWALLOWING_MAP)
    p = start([str(script)], tmp_path)
    kids = workers_of(p)
    os.kill(p.pid, signal.SIGKILL)
    p.wait(STOP_BOUND)
    gone = wait_for(lambda: not alive(kids), STOP_BOUND)
    assert gone, f"workers outlived their parent: {describe(alive(kids))}"


@pytest.mark.parametrize("where", ["parent", "group"])
def test_ctrl_c_stops_map_items_and_its_workers(tmp_path, where):
    # "group" is a terminal's Ctrl-C (every process of the job); "parent": kill -INT of the parent only
    p = start([str(_script(tmp_path))], tmp_path)
    kids = workers_of(p)
    t0 = time.monotonic()
    (os.killpg(p.pid, signal.SIGINT) if where == "group" else os.kill(p.pid, signal.SIGINT))
    try:
        p.wait(STOP_BOUND)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the parent did not end: {describe([p.pid, *alive(kids)])}")
    assert wait_for(lambda: not alive(kids), STOP_BOUND - (time.monotonic() - t0)), alive(kids)
    assert time.monotonic() - t0 < STOP_BOUND


@pytest.fixture(scope="module")
def big_replay(tmp_path_factory):
    """A synthetic replay large enough that a build's workers live for a few seconds."""
    return write_replay(tmp_path_factory.mktemp("big"), {"train": 1500, "valid_seen": 10, "valid_unseen": 10})


BUILD = ["-m", "qagen.cli", "build", "--no-ingest", "--workers", "2"]


@pytest.mark.slow
def test_build_workers_die_with_a_killed_parent(big_replay, tmp_path):
    p = start([*BUILD, "--replay", str(big_replay), "--out", str(tmp_path / "out")], tmp_path)
    kids = workers_of(p)
    os.kill(p.pid, signal.SIGKILL)
    p.wait(STOP_BOUND)
    assert wait_for(lambda: not alive(kids), STOP_BOUND), f"build workers {alive(kids)} outlived their parent"
    assert not (tmp_path / "out").exists()  # the killed build's stage is hidden beside it
    m = build(big_replay, tmp_path / "out", alfred=False, progress=False, workers=1,
              splits=["valid_seen", "valid_unseen", "train"])  # and the next build clears it
    assert m["splits"]["train"]["rows"] > 0
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out"]


@pytest.mark.slow
def test_ctrl_c_stops_a_build_and_leaves_nothing(big_replay, tmp_path):
    p = start([*BUILD, "--replay", str(big_replay), "--out", str(tmp_path / "out")], tmp_path)
    kids = workers_of(p)
    t0 = time.monotonic()
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=STOP_BOUND)
    assert wait_for(lambda: not alive(kids), STOP_BOUND - (time.monotonic() - t0)), alive(kids)
    assert p.returncode == 130 and time.monotonic() - t0 < STOP_BOUND, (p.returncode, err)
    assert "qagen: interrupted" in err.splitlines()[-1] and "Traceback" not in err, err
    assert list(tmp_path.iterdir()) == []


def _slow_replay(tmp_path: Path) -> subprocess.Popen:
    """The ``replay`` CLI, with ``--workers 2``, on hand-made episodes replayed slowly (the
    geometry backend made to sleep a minute an episode)."""
    from .replay.handmade import low, trajectory, write_tree

    trajs = {f"look/trial_T0000_hand_{i:06d}": trajectory([low("RotateRight", 0), low("MoveAhead", 0)],
                                                          task_id=f"trial_T0000_hand_{i:06d}")
             for i in range(8)}
    tree = write_tree(tmp_path / "alfred", {"valid_seen": trajs})
    runner = tmp_path / "slow_replay.py"
    runner.write_text(textwrap.dedent("""
        import sys, time
        import replay.geometry as g
        real = g.GeometryBackend.replay

        def slow(self, *a, **k):  # every episode takes a minute: the workers are caught alive
            time.sleep(60)
            return real(self, *a, **k)

        g.GeometryBackend.replay = slow
        from replay.cli import main
        sys.argv = ["replay", *sys.argv[1:]]
        main()
    """))
    return start([str(runner), "--splits", "valid_seen", "--out", str(tmp_path / "r"), "--alfred", str(tree),
                  "--backend", "geometry", "--workers", "2"], tmp_path)


@pytest.mark.slow
def test_replay_workers_die_with_a_killed_parent(tmp_path):
    p = _slow_replay(tmp_path)
    kids = workers_of(p)
    os.kill(p.pid, signal.SIGKILL)
    p.wait(STOP_BOUND)
    gone = wait_for(lambda: not alive(kids), STOP_BOUND)
    assert gone, f"workers outlived their parent: {describe(alive(kids))}"


@pytest.mark.slow
def test_sigterm_of_the_replay_parent_stops_it_cleanly(tmp_path):
    p = _slow_replay(tmp_path)
    kids = workers_of(p)
    t0 = time.monotonic()
    os.kill(p.pid, signal.SIGTERM)  # the parent only, as `kill PID` or a scheduler does
    _, err = p.communicate(timeout=STOP_BOUND)
    assert wait_for(lambda: not alive(kids), STOP_BOUND - (time.monotonic() - t0)), alive(kids)
    assert p.returncode == 143 and err.strip().splitlines()[-1] == "replay: terminated", err
    assert "Traceback" not in err


HOOKED_MAP = textwrap.dedent("""
    import os, sys, time
    from pathlib import Path
    from qagen.plumbing.executor import map_items, on_worker_exit

    def init(folder):  # as a backend would: close the simulator however the worker ends
        on_worker_exit(lambda: (Path(folder) / f"closed-{os.getpid()}").write_text("ok"))

    def work(x):
        (Path(sys.argv[1]) / f"started-{os.getpid()}").touch()  # its hook is registered by now
        time.sleep(float(sys.argv[2]))
        return x

    if __name__ == "__main__":
        print(map_items(work, list(range(4)), workers=2, progress=False, initializer=init,
                        initargs=(sys.argv[1],)), flush=True)
""")


@pytest.mark.parametrize("end", ["normal", "SIGKILL of the parent"])
def test_on_worker_exit_runs_in_every_worker_however_it_ends(tmp_path, end):
    script = tmp_path / "hooked.py"
    script.write_text(HOOKED_MAP)
    p = start([str(script), str(tmp_path), "0.5" if end == "normal" else "60"], tmp_path)
    kids = workers_of(p)
    if end == "normal":
        out, _ = p.communicate(timeout=60)
        assert out.strip() == "[0, 1, 2, 3]"
    else:
        # Killed once both run an item: a worker killed before its initializer registered the
        # hook has nothing to run.
        assert wait_for(lambda: all((tmp_path / f"started-{k}").exists() for k in kids), 30)
        os.kill(p.pid, signal.SIGKILL)
    assert wait_for(lambda: not alive(kids), STOP_BOUND)
    assert sorted(f.name for f in tmp_path.glob("closed-*")) == sorted(f"closed-{k}" for k in kids)
