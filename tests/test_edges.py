"""Every bad input a user can give (a damaged file, a wrong flag, a full disk...) through the
CLIs in-process: the exit code, one error line naming the file or flag, no traceback, nothing
changed on disk."""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from typer.testing import CliRunner

from qagen.cli import app as qagen_app
from qagen.corpus.build import build
from replay import run_replay
from replay.cli import app as replay_app

from .extras import need
from .qagen.qa_synth import write_replay
from .replay.handmade import fetch_apple, low, trajectory, write_tree


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    """A synthetic replay folder and the release built from it; a hand-made ALFRED tree and its
    replay (valid_seen and valid_unseen). Each test works on copies."""
    root = tmp_path_factory.mktemp("sources")
    synth = write_replay(root / "synth")
    build(synth, root / "release", alfred=False, progress=False, workers=1)
    trajs = {
        "valid_seen": {
            "look/trial_T0000_hand_000001": trajectory(fetch_apple(), task_id="trial_T0000_hand_000001")
        },
        "valid_unseen": {
            "look/trial_T0000_hand_000002": trajectory(
                [low("RotateRight", 0), low("MoveAhead", 0)], task_id="trial_T0000_hand_000002"
            )
        },
    }
    tree = write_tree(root / "alfred", trajs)
    run_replay(
        ["valid_seen", "valid_unseen"],
        root / "replayed",
        alfred=tree,
        backend="geometry",
        workers=1,
        progress=False,
    )
    return root


@pytest.fixture()
def ws(sources, tmp_path):
    """The workspace of one test: copies of the sources, and an empty folder."""
    for name in ("synth", "release", "alfred", "replayed"):
        shutil.copytree(sources / name, tmp_path / name)
    (tmp_path / "empty").mkdir()
    (tmp_path / "a_file").write_text("not a folder\n")
    return tmp_path


def snapshot(root: Path) -> dict[str, str]:
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        for p in sorted(root.rglob("*"))
    }


def truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


@dataclass
class Row:
    name: str
    app: str  # "qagen" | "replay"
    args: list[str]  # "{ws}" is the workspace
    code: int
    says: tuple[str, ...]  # all in the one error line
    setup: Callable[[Path], None] | None = None
    env: dict[str, str] = field(default_factory=dict)
    extra: str | None = None  # the command stops on a missing extra before it reads its input


def _trunc(rel: str) -> Callable[[Path], None]:
    return lambda ws: truncate(ws / rel)


def _two_releases(ws: Path) -> None:
    """{ws}/releases: v1 as releases/v1 is (priors version 1, generator 1.0), v2 the synthetic one."""
    (ws / "releases" / "v1").mkdir(parents=True)
    (ws / "releases" / "v1" / "priors.json").write_text('{"priors_version": "1", "max_per_type": 10}')
    (ws / "releases" / "v1" / "manifest.json").write_text('{"generator_version": "1.0", "splits": {}}')
    shutil.copytree(ws / "release", ws / "releases" / "v2")


BUILD = ["build", "--no-ingest", "--workers", "1"]
ROWS = [
    # the bad inputs each command must name in one line
    Row(
        "build-replay-missing",
        "qagen",
        [*BUILD, "--replay", "{ws}/nonexistent", "--out", "{ws}/x"],
        1,
        ("--replay {ws}/nonexistent: no such folder", "replay --splits"),
    ),
    Row(
        "build-replay-empty",
        "qagen",
        [*BUILD, "--replay", "{ws}/empty", "--out", "{ws}/x"],
        1,
        ("states/train.parquet is missing", "replay --splits train --out {ws}/empty"),
    ),
    Row(
        "build-over-a-release",
        "qagen",
        [
            *BUILD,
            "--replay",
            "{ws}/synth",
            "--out",
            "{ws}/release",
            "--splits",
            "valid_seen",
            "--priors",
            "{ws}/release/priors.json",
        ],
        1,
        ("--out {ws}/release: the folder holds a release", "--force"),
    ),
    Row(
        "build-unknown-split",
        "qagen",
        [*BUILD, "--replay", "{ws}/synth", "--out", "{ws}/x", "--splits", "valid_seen,nosuchsplit"],
        2,
        ("--splits: unknown split 'nosuchsplit'", "train, valid_seen, valid_unseen"),
    ),
    Row(
        "build-test-split",
        "qagen",
        [*BUILD, "--replay", "{ws}/synth", "--out", "{ws}/x", "--splits", "tests_seen"],
        2,
        ("tests_seen has no plan",),
    ),
    Row(
        "replay-unknown-split",
        "replay",
        ["--splits", "valid_seen,nosuchsplit", "--out", "{ws}/x", "--alfred", "{ws}/alfred"],
        2,
        ("--splits: unknown split 'nosuchsplit'",),
    ),
    Row(
        "replay-report-truncated-states",
        "replay",
        ["report", "{ws}/synth"],
        1,
        (
            "{ws}/synth/states/valid_seen.parquet: unreadable Parquet (truncated?)",
            "replay --splits valid_seen --out {ws}/synth --force",
        ),
        _trunc("synth/states/valid_seen.parquet"),
    ),
    Row(
        "validate-truncated-replay",
        "qagen",
        ["validate", "{ws}/release", "--replay", "{ws}/synth"],
        1,
        (
            "{ws}/synth/states/valid_seen.parquet: unreadable Parquet (truncated?)",
            "replay --splits valid_seen",
        ),
        _trunc("synth/states/valid_seen.parquet"),
    ),
    Row(
        "build-truncated-states",
        "qagen",
        [*BUILD, "--replay", "{ws}/synth", "--out", "{ws}/x"],
        1,
        (
            "{ws}/synth/states/valid_seen.parquet: unreadable Parquet (truncated?)",
            "replay --splits valid_seen",
        ),
        _trunc("synth/states/valid_seen.parquet"),
    ),
    Row(
        "build-truncated-episodes",
        "qagen",
        [*BUILD, "--replay", "{ws}/synth", "--out", "{ws}/x"],
        1,
        ("{ws}/synth/episodes/train.parquet: unreadable Parquet (truncated?)",),
        _trunc("synth/episodes/train.parquet"),
    ),
    Row(
        "build-priors-missing",
        "qagen",
        [
            *BUILD,
            "--replay",
            "{ws}/synth",
            "--out",
            "{ws}/x",
            "--splits",
            "valid_seen",
            "--priors",
            "{ws}/nonexistent.json",
        ],
        1,
        ("--priors {ws}/nonexistent.json: no such file",),
    ),
    Row(
        "build-priors-not-json",
        "qagen",
        [
            *BUILD,
            "--replay",
            "{ws}/synth",
            "--out",
            "{ws}/x",
            "--splits",
            "valid_seen",
            "--priors",
            "{ws}/a_file",
        ],
        1,
        ("--priors {ws}/a_file: not a priors.json",),
    ),
    Row(
        "build-priors-of-an-older-generator",
        "qagen",
        [*BUILD, "--replay", "{ws}/synth", "--out", "{ws}/x", "--splits", "valid_seen",
         "--priors", "{ws}/releases/v1/priors.json"],
        1,
        ("--priors {ws}/releases/v1/priors.json: written by generator 1.0 (priors version 1;",
         "take the priors of the newest release, {ws}/releases/v2/priors.json"),
        _two_releases,
    ),
    # the rest of the suite's bad inputs, and a few more
    Row(
        "build-no-priors-no-train",
        "qagen",
        [*BUILD, "--replay", "{ws}/synth", "--out", "{ws}/x", "--splits", "valid_seen"],
        2,
        ("priors are fitted on train",),
    ),
    Row(
        "build-max-per-type-0",
        "qagen",
        [*BUILD, "--replay", "{ws}/synth", "--out", "{ws}/x", "--max-per-type", "0"],
        2,
        ("--max-per-type must be at least 1",),
    ),
    Row(
        "build-workers-negative",
        "qagen",
        ["build", "--workers", "-1", "--replay", "{ws}/synth", "--out", "{ws}/x"],
        2,
        ("--workers",),
    ),
    Row(
        "build-out-is-a-file",
        "qagen",
        [*BUILD, "--replay", "{ws}/synth", "--out", "{ws}/a_file"],
        2,
        ("--out {ws}/a_file: is a file",),
    ),
    Row(
        "build-out-holds-replay",
        "qagen",
        [*BUILD, "--replay", "{ws}/synth", "--out", "{ws}", "--force"],
        2,
        ("holds --replay",),
    ),
    Row(
        "build-holdout-missing",
        "qagen",
        [
            *BUILD,
            "--replay",
            "{ws}/synth",
            "--out",
            "{ws}/x",
            "--holdout",
            "{ws}/none.json",
            "--holdout-set",
            "0",
        ],
        1,
        ("--holdout {ws}/none.json",),
    ),
    Row("build-unknown-flag", "qagen", ["build", "--nosuch"], 2, ("No such option: --nosuch", "--help")),
    Row("build-missing-flag", "qagen", ["build", "--out", "{ws}/x"], 2, ("Missing option '--replay'",)),
    Row(
        "build-not-a-number",
        "qagen",
        ["build", "--replay", "{ws}/synth", "--out", "{ws}/x", "--seed", "x"],
        2,
        ("'--seed'",),
    ),
    Row(
        "validate-missing",
        "qagen",
        ["validate", "{ws}/nonexistent"],
        1,
        ("{ws}/nonexistent: no such release",),
    ),
    Row("stats-missing", "qagen", ["stats", "{ws}/nonexistent"], 1, ("{ws}/nonexistent",), extra="stats"),
    Row("holdout-missing", "qagen", ["holdout", "{ws}/nonexistent"], 1, ("{ws}/nonexistent",)),
    Row("card-missing", "qagen", ["card", "{ws}/nonexistent"], 1, ("{ws}/nonexistent",)),
    Row("audit-missing", "qagen", ["audit", "{ws}/nonexistent"], 1, ("{ws}/nonexistent",), extra="audit"),
    Row("replay-no-splits", "replay", ["--out", "{ws}/x"], 2, ("give --splits and --out",)),
    Row(
        "replay-unknown-backend",
        "replay",
        ["--splits", "valid_seen", "--out", "{ws}/x", "--backend", "unity"],
        2,
        ("unknown --backend 'unity'",),
    ),
    Row(
        "replay-unknown-executor",
        "replay",
        ["--splits", "valid_seen", "--out", "{ws}/x", "--executor", "slurm"],
        2,
        ("unknown --executor 'slurm'",),
    ),
    Row(
        "replay-workers-negative",
        "replay",
        ["--splits", "valid_seen", "--out", "{ws}/x", "--workers", "-2"],
        2,
        ("--workers",),
    ),
    Row(
        "replay-alfred-missing",
        "replay",
        ["--splits", "valid_seen", "--out", "{ws}/x", "--alfred", "{ws}/nonexistent"],
        1,
        ("--alfred {ws}/nonexistent: no such",),
    ),
    Row(
        "replay-out-is-a-file",
        "replay",
        ["--splits", "valid_seen", "--out", "{ws}/a_file"],
        2,
        ("is a file",),
    ),
    Row("replay-report-not-a-replay", "replay", ["report", "{ws}/empty"], 2, ("no replay output",)),
]
APPS = {"qagen": qagen_app, "replay": replay_app}


@pytest.mark.parametrize("row", ROWS, ids=[r.name for r in ROWS])
def test_bad_input_is_one_line_and_changes_nothing(row, ws, monkeypatch):
    if row.extra:
        need(row.extra)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("QAGEN_TRACEBACK", raising=False)
    if row.setup:
        row.setup(ws)
    before = snapshot(ws)
    r = CliRunner().invoke(APPS[row.app], [a.replace("{ws}", str(ws)) for a in row.args], env=row.env)
    lines = [x for x in r.output.splitlines() if x.strip()]
    assert r.exit_code == row.code, r.output
    assert len(lines) == 1, r.output
    assert "Traceback" not in r.output and "error:" in lines[0]
    for s in row.says:
        assert s.replace("{ws}", str(ws)) in lines[0], r.output
    assert snapshot(ws) == before


def test_replay_of_one_split_into_a_folder_of_more(ws, monkeypatch):
    # was: the tables written, then KeyError: 'train' from the CLI's summary
    monkeypatch.delenv("DISPLAY", raising=False)
    r = CliRunner().invoke(
        replay_app,
        [
            "--splits",
            "valid_seen",
            "--out",
            str(ws / "replayed"),
            "--alfred",
            str(ws / "alfred"),
            "--workers",
            "1",
            "--quiet",
        ],
    )
    assert r.exit_code == 0, r.output
    assert "valid_seen: 1 ok" in r.output and "valid_unseen" not in r.output
    assert "Traceback" not in r.output


def test_force_replaces_a_release_whole(ws):
    # was: the manifest replaced, the train shards left behind unlisted
    r = CliRunner().invoke(
        qagen_app,
        [
            *BUILD,
            "--replay",
            str(ws / "synth"),
            "--out",
            str(ws / "release"),
            "--splits",
            "valid_seen",
            "--priors",
            str(ws / "release/priors.json"),
            "--force",
        ],
    )
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (ws / "release").iterdir()) == [
        "annotations",
        "episodes",
        "manifest.json",
        "ood",
        "priors.json",
        "rules.json",
        "valid_seen",
    ]
    assert not [p for p in ws.iterdir() if p.name.startswith(".")]  # no stage, no lock left
    assert CliRunner().invoke(qagen_app, ["validate", str(ws / "release")]).exit_code == 0


def test_validate_names_a_truncated_shard(ws):
    # was: "sha256 differs", then 11 lines of "the shards hold none"
    truncate(ws / "release/valid_seen/part-00000.parquet")
    r = CliRunner().invoke(qagen_app, ["validate", str(ws / "release")])
    assert r.exit_code == 1
    assert f"{ws}/release/valid_seen/part-00000.parquet: unreadable Parquet (truncated?)" in r.output
    assert "qagen build" in r.output and "hold none" not in r.output and "Traceback" not in r.output
    assert len([x for x in r.output.splitlines() if x.startswith("  - ")]) == 2  # the shard, counts skipped


def test_an_internal_error_is_one_line_and_the_switch_shows_the_traceback(ws, monkeypatch):
    need("stats")  # `qagen stats` checks its extra before it calls write_stats
    import qagen.release.stats

    def broken(*a, **k):
        raise KeyError("train")

    monkeypatch.setattr(qagen.release.stats, "write_stats", broken)
    r = CliRunner().invoke(qagen_app, ["stats", str(ws / "release")])
    assert r.exit_code == 1 and r.output.strip().count("\n") == 0
    assert "internal error: KeyError: 'train'" in r.output and "QAGEN_TRACEBACK=1" in r.output
    for how in (
        {"args": ["stats", str(ws / "release"), "--traceback"]},
        {"args": ["stats", str(ws / "release")], "env": {"QAGEN_TRACEBACK": "1"}},
    ):
        r = CliRunner().invoke(qagen_app, how["args"], env=how.get("env"))
        assert r.exit_code == 1 and "Traceback (most recent call last)" in r.output, r.output


def test_progress_off_a_terminal_is_one_line_per_stage(ws, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    args = [
        "--splits",
        "valid_seen",
        "--out",
        str(ws / "new"),
        "--alfred",
        str(ws / "alfred"),
        "--workers",
        "1",
    ]
    r = CliRunner().invoke(replay_app, args)
    assert r.exit_code == 0, r.output
    assert "\r" not in r.output
    assert [x for x in r.output.splitlines() if x.startswith("replay valid_seen: 1 episodes in ")]
    r = CliRunner().invoke(replay_app, [*args, "--force", "--quiet"])
    assert r.exit_code == 0, r.output
    assert not [x for x in r.output.splitlines() if x.startswith("replay valid_seen:")]


def _commands(cmd, path=()):
    yield path, cmd
    for name, sub in getattr(cmd, "commands", {}).items():
        yield from _commands(sub, (*path, name))


@pytest.mark.parametrize("name", ["qagen", "replay"])
def test_help_fits_80_columns_with_an_example(name):
    import typer

    root = typer.main.get_command(APPS[name])
    commands = list(_commands(root))
    assert len(commands) > 1  # the group and its commands
    for path, _ in commands:
        r = CliRunner().invoke(APPS[name], [*path, "--help"], terminal_width=80, env={"COLUMNS": "80"})
        assert r.exit_code == 0, r.output
        long = [x for x in r.output.splitlines() if len(x) > 80]
        assert not long, (path, long)
        cut = [x for x in r.output.splitlines() if x.endswith("...") and not x.startswith("Usage:")]
        assert "…" not in r.output and not cut, (path, cut)
        assert "Example:" in r.output, (path, r.output)
