"""A build's output folder: a second build of the same --out refuses, a full disk leaves nothing,
a killed build's leftovers are cleared by the next one."""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qagen.cli import app as qagen_app
from qagen.plumbing import fileio
from qagen.plumbing.outdir import lock_path, stage_path
from replay.cli import app as replay_app

from .qagen.qa_synth import write_replay
from .replay.handmade import fetch_apple, trajectory, write_tree

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    return write_replay(tmp_path_factory.mktemp("synth"))


def _build(synth, out, *extra):
    return CliRunner().invoke(qagen_app, ["build", "--replay", str(synth), "--out", str(out), "--no-ingest",
                                          "--no-progress", *extra])


def _one_line(r, code, *says):
    lines = [x for x in r.output.splitlines() if x.strip()]
    assert r.exit_code == code and len(lines) == 1 and "Traceback" not in r.output, r.output
    for s in says:
        assert s in lines[0], r.output


def _files(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*"))


def test_a_second_build_of_the_same_out_refuses(synth, tmp_path):
    out = tmp_path / "corpus"
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys, time
            from qagen.plumbing.outdir import staged_output
            with staged_output({str(out)!r}) as stage:
                (stage / "half.parquet").write_bytes(b"PAR1")
                print("writing", flush=True)
                time.sleep(60)
        """)],
        env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "writing"
        r = _build(synth, out)
        _one_line(r, 1, f"{out}: another build (pid {holder.pid}) is writing it")
        assert not out.exists()
    finally:
        holder.send_signal(signal.SIGKILL)  # a build killed mid-way: its lock goes with it
        holder.wait()
    assert stage_path(out).exists()  # what it left, hidden beside --out
    r = _build(synth, out, "--workers", "1")
    assert r.exit_code == 0, r.output
    assert not stage_path(out).exists() and not lock_path(out).exists()
    assert (out / "manifest.json").exists() and not (out / "half.parquet").exists()


def _enospc_writer(monkeypatch, when):
    """pq.write_table that writes half the file, then fails as a full disk does, for paths
    ``when(path)`` selects."""
    real = pq.write_table

    def write(table, where, **kw):
        if not when(str(where)):
            return real(table, where, **kw)
        real(table, where, **kw)
        data = Path(where).read_bytes()
        Path(where).write_bytes(data[: len(data) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(fileio.pq, "write_table", write)

    class Writer(pq.ParquetWriter):  # what a file written a row group at a time ends in
        def __init__(self, where, *a, **kw):
            super().__init__(where, *a, **kw)
            self.path = str(where)

        def close(self):
            was_open = self.is_open  # pyarrow closes again when the writer is collected
            super().close()
            if was_open and when(self.path):
                data = Path(self.path).read_bytes()
                Path(self.path).write_bytes(data[: len(data) // 2])
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(fileio.pq, "ParquetWriter", Writer)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_full_disk_while_writing_shards_is_one_line_and_leaves_nothing(synth, tmp_path, monkeypatch,
                                                                         workers):
    # the second split's shard fails: the train shard and priors are already written
    _enospc_writer(monkeypatch, lambda p: "valid_unseen" in p)  # forked workers inherit the patch
    r = _build(synth, tmp_path / "corpus", "--workers", workers)
    _one_line(r, 1, "no space left on the device")
    assert _files(tmp_path) == []  # no release, no stage, no lock, no temp file


def test_a_full_disk_while_writing_replay_tables_keeps_the_old_ones(tmp_path, monkeypatch):
    tree = write_tree(tmp_path / "alfred", {"valid_seen": {
        "look/trial_T0000_hand_000001": trajectory(fetch_apple(), task_id="trial_T0000_hand_000001")}})
    args = ["--splits", "valid_seen", "--out", str(tmp_path / "r"), "--alfred", str(tree), "--workers", "1",
            "--backend", "geometry", "--quiet"]
    monkeypatch.delenv("DISPLAY", raising=False)
    assert CliRunner().invoke(replay_app, args).exit_code == 0
    scenes = tmp_path / "r/scenes/valid_seen.parquet"
    before = scenes.read_bytes()
    files = _files(tmp_path / "r")
    _enospc_writer(monkeypatch, lambda p: "/scenes/" in p)
    r = CliRunner().invoke(replay_app, [*args, "--force"])
    _one_line(r, 1, f"{scenes}: no space left on the device")
    stamp = tmp_path / "r/states/valid_seen.json"
    # no temp file left, the old scenes intact; the split lost its stamp, so nothing takes it as finished
    assert scenes.read_bytes() == before and not stamp.exists()
    assert set(_files(tmp_path / "r")) == set(files) - {"states/valid_seen.json"}
    r = CliRunner().invoke(qagen_app, ["build", "--replay", str(tmp_path / "r"), "--out", str(tmp_path / "c"),
                                       "--splits", "valid_seen", "--priors", str(tmp_path / "none.json")])
    assert r.exit_code == 1 and "states/valid_seen.json is missing" in r.output, r.output


def test_force_swaps_a_finished_release_in_one_piece(synth, tmp_path):
    out = tmp_path / "corpus"
    assert _build(synth, out, "--workers", "1").exit_code == 0
    (out / "extra.txt").write_text("someone's notes\n")  # not the build's: goes with the old folder
    first = (out / "manifest.json").read_bytes()
    r = _build(synth, out, "--workers", "1", "--seed", "7", "--force")
    assert r.exit_code == 0, r.output
    assert not (out / "extra.txt").exists() and (out / "manifest.json").read_bytes() != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["corpus"]
    assert CliRunner().invoke(qagen_app, ["validate", str(out)]).exit_code == 0
    shutil.rmtree(out)


def test_a_process_forked_by_a_killed_build_does_not_keep_its_output_locked(tmp_path):
    """A build's workers are forked while it holds the output's lock. Killed with it, a worker that
    takes a moment to exit kept the inherited lock, and the next build was refused as busy."""
    from qagen.plumbing import outdir

    code = textwrap.dedent("""
        import os, sys, time
        from pathlib import Path
        from qagen.plumbing import outdir
        with outdir._lock(Path(sys.argv[1])):
            child = os.fork()
            if child == 0:  # a worker that outlives its parent by a few seconds
                time.sleep(20)
                os._exit(0)
            print(child, flush=True)
            time.sleep(60)
    """)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True)
    child = int(p.stdout.readline())
    try:
        os.kill(p.pid, signal.SIGKILL)
        p.wait(10)
        os.kill(child, 0)  # still alive, as a worker in its grace period is
        assert outdir.lock_path(out).exists()  # the killed build left its lock file
        with outdir._lock(out):  # and the next build takes the lock all the same
            pass
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(child, signal.SIGKILL)
