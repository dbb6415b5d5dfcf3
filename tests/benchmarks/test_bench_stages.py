"""benchmarks/bench_stages.py: which splits the audit fits and the rule reader answers, that a
run without train reuses saved priors, that a stage runs from its checkout with that checkout
alone on the path and stops at its first failing command, and that a baseline's files are its
ref's (releases aside) without touching the repository's worktrees."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.bench_stages import audit_splits, eval_splits, export_ref, stage_commands, timed

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("splits, fit, scored, answered", [
    (["train", "valid_seen", "valid_unseen"], "train", "valid_seen,valid_unseen",
     ["valid_seen", "valid_unseen"]),
    (["valid_unseen"], "valid_unseen", "valid_unseen", ["valid_unseen"]),
    (["train"], "train", "train", ["train"]),
])
def test_audit_and_rule_reader_splits(splits, fit, scored, answered):
    assert audit_splits(splits) == (fit, scored)
    assert eval_splits(splits) == answered


def test_the_nines_build_reuses_priors_only_without_train(tmp_path):
    priors = tmp_path / "priors.json"
    full = stage_commands(tmp_path, tmp_path, ["train", "valid_seen"], 2, 14, priors)
    valid = stage_commands(tmp_path, tmp_path, ["valid_unseen"], 2, 14, priors)
    assert "--priors" not in full["build"][0]
    assert valid["build"][0][-2:] == ["--priors", str(priors)]
    # the extended build always reads the nine's priors of the same corpus
    assert full["build --config extended"][0][-4:-2] == ["--priors", str(tmp_path / "corpus" / "priors.json")]
    # one prompts and one score command per answered split, the score reading what prompts wrote
    assert [c[c.index("--split") + 1] for c in full["prompts --rule"]] == ["valid_seen"]
    assert full["score"][0][4] == str(tmp_path / "prompts" / "valid_seen.predictions.jsonl")


def test_a_stage_runs_from_its_checkout_and_stops_at_its_first_failure(tmp_path):
    checks_path = "import os, sys; sys.exit(0 if os.environ['PYTHONPATH'] == os.getcwd() else 5)"
    touch = "open('second', 'w').close()"
    run = timed([[sys.executable, "-c", checks_path], [sys.executable, "-c", touch]], tmp_path)
    assert run.code == 0 and (tmp_path / "second").is_file() and run.wall > 0 and run.rss > 0
    (tmp_path / "second").unlink()
    run = timed([[sys.executable, "-c", "import sys; sys.exit(3)"], [sys.executable, "-c", touch]], tmp_path)
    assert run.code == 3 and not (tmp_path / "second").exists()


def git(*args: str) -> bytes:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, check=True).stdout


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(), reason="a git checkout")
def test_a_baseline_is_its_refs_files_without_releases(tmp_path):
    worktrees = git("worktree", "list")
    commit = export_ref(ROOT, "HEAD", tmp_path / "base")
    assert commit == git("rev-parse", "HEAD").decode().strip()
    assert (tmp_path / "base" / "qagen" / "__init__.py").read_bytes() == git("show", "HEAD:qagen/__init__.py")
    assert not (tmp_path / "base" / "releases").exists()
    assert git("worktree", "list") == worktrees
    with pytest.raises(subprocess.CalledProcessError):
        export_ref(ROOT, "no-such-ref-anywhere", tmp_path / "other")


def test_the_fresh_replay_runs_into_a_folder_of_its_own_emptied_before_each_run(tmp_path):
    """Ingest inside the replay's process (as a fresh `make replay`): an empty folder every round,
    never the replay folder the later stages read; its time is in no pipeline multiple."""
    from benchmarks.bench_report import PATHS
    from benchmarks.bench_stages import FRESH_DIR, FRESH_REPLAY
    from benchmarks.run import prepare

    cmds = stage_commands(tmp_path, tmp_path, ["valid_seen"], 2, 14, tmp_path / "priors.json")
    (cmd,) = cmds[FRESH_REPLAY]
    out = cmd[cmd.index("--out") + 1]
    assert out == str(tmp_path / FRESH_DIR) and "--force" not in cmd
    assert all(out not in " ".join(c) for name, cs in cmds.items() if name != FRESH_REPLAY for c in cs)
    assert list(cmds).index(FRESH_REPLAY) == list(cmds).index("replay geometry") + 1
    assert all(FRESH_REPLAY not in stages for _, stages, _ in PATHS)
    (tmp_path / FRESH_DIR / "episodes").mkdir(parents=True)
    prepare(FRESH_REPLAY, tmp_path)
    assert not (tmp_path / FRESH_DIR).exists()
