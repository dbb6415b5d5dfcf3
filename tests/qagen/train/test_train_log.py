"""``qagen train`` / ``qagen eval`` into a file or a pipe follow the project's progress rule
(qagen/plumbing/progress.py): one line per epoch (per split for eval), no per-batch bar; ``--quiet``
silences."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

pytestmark = pytest.mark.train
ROOT = Path(__file__).resolve().parents[3]
EPOCH = re.compile(r"^epoch (\d)/2: \d+ batches in \d+\.\d s, loss \d+\.\d{4}$")


def _train(corpus, out: Path, *extra: str) -> list[str]:
    release, replay = corpus
    return ["train", "--release", str(release), "--replay", str(replay), "--out", str(out),
            "--epochs", "2", "--max-episodes", "4", "--threads", "1", *extra]


def test_train_into_a_log_writes_a_line_per_epoch(corpus, tmp_path):
    log = tmp_path / "log"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with open(log, "wb") as fh:  # qagen train ... > log 2>&1
        r = subprocess.run([sys.executable, "-m", "qagen.cli", *_train(corpus, tmp_path / "r")],
                           stdout=fh, stderr=subprocess.STDOUT, env=env, timeout=300)
    text = log.read_text()
    assert r.returncode == 0, text
    assert "\r" not in text
    lines = text.splitlines()
    assert [int(m.group(1)) for m in map(EPOCH.match, lines) if m] == [1, 2], text
    assert lines[-1].startswith("trained 4 episodes, epoch 2, loss ")
    assert len(lines) <= 2 * 3 + 1, text  # a few lines per epoch at most


def test_quiet_train_and_eval_print_their_result_only(corpus, tmp_path):
    from qagen.cli import app

    run = CliRunner().invoke(app, _train(corpus, tmp_path / "r", "--quiet"))
    assert run.exit_code == 0, run.output
    assert run.output.splitlines() == [next(x for x in run.output.splitlines() if x.startswith("trained"))]
    ev = CliRunner().invoke(app, ["eval", str(tmp_path / "r"), "--out", str(tmp_path / "e"), "--splits",
                                  "valid_seen", "--qtypes", "object_yes_no", "--quiet"])
    assert ev.exit_code == 0, ev.output
    assert not any(x.startswith("eval ") for x in ev.output.splitlines()), ev.output
    loud = CliRunner().invoke(app, ["eval", str(tmp_path / "r"), "--out", str(tmp_path / "e2"),
                                    "--splits", "valid_seen", "--qtypes", "object_yes_no"])
    assert loud.exit_code == 0, loud.output
    assert re.search(r"^eval valid_seen: \d+ batches in \d+\.\d s$", loud.output, re.M), loud.output
