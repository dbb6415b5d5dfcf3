"""`qagen validate` and the generator need only the core dependencies (no torch, scikit-learn,
matplotlib, transformers, ray, duckdb, polars, datasets)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
OPTIONAL = [
    "torch",
    "transformers",
    "sklearn",
    "matplotlib",
    "ray",
    "duckdb",
    "polars",
    "datasets",
    "ai2thor",
]

BLOCKER = f"""
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {OPTIONAL!r}:
            raise ImportError("blocked optional dependency: " + name)
sys.meta_path.insert(0, Block())
"""


def _run(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    (tmp_path / "sitecustomize.py").write_text(BLOCKER)
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{ROOT}")
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300
    )


def test_blocker_really_blocks(tmp_path):
    r = _run(tmp_path, "-c", "import torch")
    assert r.returncode != 0 and "blocked optional dependency" in r.stderr


@pytest.mark.skipif(not (ROOT / "releases" / "v1" / "manifest.json").exists(), reason="no release")
def test_validate_runs_with_the_core_alone(tmp_path):
    r = _run(tmp_path, "-m", "qagen.cli", "validate", "releases/v1")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "OK" in r.stdout


@pytest.mark.skipif(not (ROOT / "releases" / "v4" / "manifest.json").exists(), reason="no release")
def test_score_runs_without_torch(tmp_path):
    """`qagen score` needs the score extra (ROUGE, BLEU), never torch or transformers."""
    preds = tmp_path / "p.jsonl"
    preds.write_text('{"question_id": "ood/ood_ordinary/00", "prediction": "no"}\n')
    r = _run(tmp_path, "-m", "qagen.cli", "score", str(preds), "--release", "releases/v4", "--json")
    assert r.returncode == 3, r.stdout + r.stderr  # one ood question of 100: the rest missing
    assert r.stderr.startswith("missing: 99 of 100 questions")
    assert '"accuracy": 1.0' in r.stdout


def test_generator_imports_with_the_core_alone(tmp_path):
    code = "import qagen; from qagen import generate, build, validate; print(generate.__name__)"
    r = _run(tmp_path, "-c", code)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("command,extra,module",
                         [("audit", "audit", "sklearn"), ("stats", "stats", "matplotlib"),
                          ("show", "stats", "matplotlib")])
def test_a_command_of_an_extra_names_it_with_the_core_alone(tmp_path, command, extra, module):
    args = {"show": ["trial_T0", "--release", "releases/v2", "--replay", str(tmp_path / "replay")],
            "stats": ["releases/v2", "--out", str(tmp_path / "figure")]}
    r = _run(tmp_path, "-m", "qagen.cli", command, *args.get(command, ["releases/v2"]))
    assert r.returncode == 1, r.stdout + r.stderr
    assert r.stderr.splitlines() == [
        f"qagen {command}: error: needs the '{extra}' extra ({module} is not installed): "
        f"pip install 'qagen[{extra}]' (or make install)"
    ]
