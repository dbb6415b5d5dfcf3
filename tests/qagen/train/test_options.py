"""TrainConfig's fields as options, spelled once: qagen train, the benchmarks, config.json -> argv."""

from __future__ import annotations

import argparse
import dataclasses
import shlex

import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.plumbing.errors import UsageError
from qagen.train import options
from qagen.train.config import ADDED_LATER, TrainConfig

from ...extras import need


def test_every_option_has_help_and_qagen_train_lists_it():
    text = CliRunner().invoke(app, ["train", "--help"], terminal_width=200).output
    for f in options.option_fields():
        assert f.metadata.get("help"), f"TrainConfig.{f.name} has no help"
        assert options.option_name(f.name) in text, f.name
    assert "--resume" in text and "--quiet" in text


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"features": "symbolic", "tied_qk_init": 0.0, "shuffle_examples": False, "match_loss": 0.0},
        {"train_qtypes": ("object_yes_no", "long_summary"), "questions_per_qtype": None, "lr": 1.5e-4},
        {"model_shape": {"d_model": 96, "num_heads": 6}, "bridge_channels": (8, 4), "max_episodes": 12},
        {"holdout_set": 1, "holdout_qa": "temporal", "holdout_file": "h.json", "threads": 1},
    ],
)
def test_a_config_turns_into_its_command_line_and_back(kw):
    cfg = TrainConfig(release="releases/v4", out="runs/x", replay="build/replay", **kw)
    argv = options.to_argv(cfg)
    assert argv[:4] == ["--release", "releases/v4", "--out", "runs/x"]
    # the defaults are not spelled out: only what differs from them
    assert len(argv) == 2 * (3 + len(kw)) - sum(isinstance(v, bool) for v in kw.values())
    parsed = _parse(argv)
    assert options.from_options(parsed) == dataclasses.replace(cfg, progress=True)


def _parse(argv: list[str]) -> dict:
    """The option values typer would pass (strings; flags as bools)."""
    out, i = {}, 0
    while i < len(argv):
        name = argv[i][2:]
        if name.startswith("no-") and name[3:].replace("-", "_") in {f.name for f in options.option_fields()}:
            out[name[3:].replace("-", "_")] = False
            i += 1
        elif i + 1 == len(argv) or argv[i + 1].startswith("--"):
            out[name.replace("-", "_")] = True
            i += 1
        else:
            out[name.replace("-", "_")] = argv[i + 1]
            i += 2
    return out


def test_the_printed_line_trains_the_same_config(corpus, tmp_path):
    need("train")
    release, replay = corpus
    cfg = TrainConfig(release=str(release), out=str(tmp_path / "a"), replay=str(replay), epochs=1,
                      max_episodes=4, questions_per_type=1, train_qtypes=("object_yes_no", "long_summary"))
    args = shlex.split(options.train_command(cfg))[1:]
    r = CliRunner().invoke(app, [*args, "--quiet"])
    assert r.exit_code == 0, r.output
    from qagen.plumbing.fileio import read_json

    saved = TrainConfig.from_dict(read_json(tmp_path / "a" / "config.json"))
    assert dataclasses.replace(saved, progress=cfg.progress) == cfg


def test_bad_values_are_usage_errors_naming_the_option():
    with pytest.raises(UsageError, match="--questions-per-qtype: 'simple_just_before': expected qtype=N"):
        options.from_options({"release": "r", "out": "o", "questions_per_qtype": "simple_just_before"})
    with pytest.raises(UsageError, match="features"):
        options.from_options({"release": "r", "out": "o", "features": "pixels"})


def test_qagen_train_reports_a_bad_value_as_a_usage_error():
    need("train")  # without it, `qagen train` stops first on the missing extra (exit 1)
    r = CliRunner().invoke(app, ["train", "--release", "r", "--out", "o", "--epochs", "0"])
    assert r.exit_code == 2 and r.output.startswith("qagen: error: config epochs: must be >= 1")


def test_benchmark_arguments_take_help_and_defaults_from_the_dataclass():
    ap = argparse.ArgumentParser()
    options.add_arguments(ap, ["epochs", "shuffle_examples", "questions_per_qtype"], {"epochs": 2})
    a = ap.parse_args([])
    assert a.epochs == 2 and a.shuffle_examples is True
    assert a.questions_per_qtype == TrainConfig(release="r", out="o").questions_per_qtype
    a = ap.parse_args(
        ["--no-shuffle-examples", "--questions-per-qtype", "simple_just_after=3", "--epochs", "5"]
    )
    assert (a.epochs, a.shuffle_examples, a.questions_per_qtype) == (5, False, {"simple_just_after": 3})
    assert "passes over the train episodes" in ap.format_help()


def test_a_saved_config_without_a_later_field_keeps_the_value_it_was_trained_with():
    d = TrainConfig(release="r", out="o").to_dict()
    for name in ADDED_LATER:
        del d[name]
    old = TrainConfig.from_dict(d)
    assert all(getattr(old, k) == v for k, v in ADDED_LATER.items())
    assert TrainConfig(release="r", out="o").match_loss > 0  # a new run gets today's default
