"""A command whose optional extra is missing says so in one line, exit 1, before any work (in-process,
the extra's imports blocked; tests/test_core_only.py runs a few in a core-only interpreter)."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from qagen.cli import app as qagen_app
from qagen.plumbing.extras import EXTRAS, MissingExtra, require
from replay.cli import app as replay_app

CASES = [  # (app, command line, the extra it needs); paths need not exist: the check comes first
    ("qagen", ["audit", "{tmp}/release"], "audit"),
    ("qagen", ["stats", "{tmp}/release", "--out", "{tmp}/figure"], "stats"),
    ("qagen", ["show", "trial_T0", "--release", "{tmp}/release", "--replay", "{tmp}/replay"], "stats"),
    ("qagen", ["show", "--sample", "2", "--release", "{tmp}/release", "--replay", "{tmp}/replay"], "stats"),
    ("qagen", ["train", "--release", "{tmp}/release", "--out", "{tmp}/run"], "train"),
    ("qagen", ["eval", "{tmp}/run", "--out", "{tmp}/eval"], "train"),
    ("qagen", ["build", "--replay", "{tmp}/replay", "--out", "{tmp}/out", "--executor", "ray"], "ray"),
    ("replay", ["--splits", "valid_seen", "--out", "{tmp}/out", "--executor", "ray"], "ray"),
]
APPS = {"qagen": qagen_app, "replay": replay_app}


def _block(monkeypatch, extra: str) -> None:
    """As if ``extra`` were not installed: ``import <module>`` fails for each of its modules."""
    for name in [m for m in sys.modules if m.split(".")[0] in EXTRAS[extra]] + list(EXTRAS[extra]):
        monkeypatch.setitem(sys.modules, name, None)


@pytest.mark.parametrize("app,args,extra", CASES, ids=[f"{c[0]} {c[1][0]} ({c[2]})" for c in CASES])
def test_a_command_names_the_extra_it_needs_in_one_line(app, args, extra, tmp_path, monkeypatch):
    _block(monkeypatch, extra)
    r = CliRunner().invoke(APPS[app], [a.replace("{tmp}", str(tmp_path)) for a in args])
    assert r.exit_code == 1, r.output
    command = "replay" if app == "replay" else f"qagen {args[0]}"
    missing = ", ".join(EXTRAS[extra]) + (" is" if len(EXTRAS[extra]) == 1 else " are")
    assert r.output == (f"{command}: error: needs the '{extra}' extra ({missing} not installed): "
                        f"pip install 'qagen[{extra}]' (or make install)\n")
    assert list(tmp_path.iterdir()) == []  # told before any work


def test_stats_without_the_figure_needs_no_extra(tmp_path, monkeypatch):
    _block(monkeypatch, "stats")
    r = CliRunner().invoke(qagen_app, ["stats", str(tmp_path / "release")])
    assert r.exit_code == 1 and "manifest.json: not found" in r.output and "extra" not in r.output


def test_require_names_every_missing_module(monkeypatch):
    _block(monkeypatch, "train")
    with pytest.raises(MissingExtra) as e:
        require("train")
    assert e.value.missing == list(EXTRAS["train"]) and e.value.command is None
    assert str(e.value).startswith("needs the 'train' extra (torch, transformers, rouge_score, "
                                   "sacrebleu are not installed)")


def test_every_extra_checked_is_one_of_pyproject():
    extras = tomllib.loads((Path(__file__).parents[3] / "pyproject.toml").read_text())
    assert set(EXTRAS) <= set(extras["project"]["optional-dependencies"])
