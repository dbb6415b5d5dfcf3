"""How fast a stop reaches every worker: the README's "Ctrl-C stops a run and its workers within
two seconds", timed.

A parent runs ``qagen.plumbing.executor.map_items`` over items that each sleep a minute, with two
workers; once both workers are up, the parent gets a signal (Ctrl-C to the whole process group as a
terminal sends it, Ctrl-C to the parent alone, SIGTERM to the parent) and the time until the parent
and every worker are gone is read from /proc. ``tests/test_lifetime.py`` checks that the stop
happens at all, with a bound a loaded machine cannot miss; this script checks the target, on a
machine quiet enough to mean it.

    python benchmarks/stop_latency.py [--repeat 5] [--target 2.0]

Exit 0 when every stop was under the target, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

SLOW_MAP = textwrap.dedent("""
    import time
    from qagen.plumbing.executor import map_items

    def slow(x):
        time.sleep(60)
        return x

    if __name__ == "__main__":
        map_items(slow, list(range(8)), workers=2, progress=False)
""")

HOW = {
    "ctrl-c (group)": lambda pid: os.killpg(pid, signal.SIGINT),
    "ctrl-c (parent)": lambda pid: os.kill(pid, signal.SIGINT),
    "sigterm (parent)": lambda pid: os.kill(pid, signal.SIGTERM),
}


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int(Path(d, "stat").read_text().rsplit(")", 1)[1].split()[1])
            except OSError:
                continue
            if ppid == pid:
                out.append(int(d.name))
    return out


def one_stop(script: Path, how: str, deadline: float = 60.0) -> float:
    """Seconds from the signal until the parent and its workers are gone (``deadline`` if never)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # A Ctrl-C reaches Python only where SIGINT is not ignored (a background job ignores it).
    was = signal.signal(signal.SIGINT, signal.SIG_DFL)
    try:
        p = subprocess.Popen([sys.executable, str(script)], env=env, start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    finally:
        signal.signal(signal.SIGINT, was)
    try:
        end = time.monotonic() + deadline
        while len(kids := _children(p.pid)) < 2:
            if time.monotonic() > end or p.poll() is not None:
                raise RuntimeError(f"no two workers appeared (exit {p.poll()})")
            time.sleep(0.02)
        t0 = time.monotonic()
        HOW[how](p.pid)
        while p.poll() is None or any(_alive(k) for k in kids):
            if time.monotonic() - t0 > deadline:
                return deadline
            time.sleep(0.01)
        return time.monotonic() - t0
    finally:
        for pid in [p.pid, *_children(p.pid)]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        p.wait()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="stops per kind of signal")
    ap.add_argument("--target", type=float, default=2.0, help="seconds a stop may take")
    args = ap.parse_args(argv)
    if not Path("/proc/self/stat").exists():
        print("stop_latency: reads /proc (Linux only)", file=sys.stderr)
        return 2
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "slow_map.py"
        script.write_text(SLOW_MAP)
        print(f"load average before: {os.getloadavg()[0]:.2f}")
        print("| stop | median s | max s | target s |\n| --- | ---: | ---: | ---: |")
        for how in HOW:
            times = [one_stop(script, how) for _ in range(args.repeat)]
            ok &= max(times) < args.target
            print(f"| {how} | {statistics.median(times):.2f} | {max(times):.2f} | {args.target:g} |")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
