"""The suite follows the extras: on a core + dev install (every other extra blocked from import)
pytest collects every module without an error, and a module that needs an extra skips naming it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from qagen.plumbing.extras import EXTRAS

from .extras import extras

ROOT = Path(__file__).resolve().parent.parent


def _blocker(blocked: set[str]) -> str:
    return f"""
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {sorted(blocked)!r}:
            raise ModuleNotFoundError("blocked optional dependency: " + name, name=name)
sys.meta_path.insert(0, Block())
"""


def test_the_extras_the_commands_check_are_the_ones_pyproject_declares():
    """`qagen.plumbing.extras.require` names an extra by the modules it checks; each must be one
    that pip installs with that extra, or the one-line hint would send a user to the wrong extra."""
    declared = extras()
    assert set(EXTRAS) <= set(declared)
    for extra, modules in EXTRAS.items():
        assert set(modules) <= set(declared[extra]), extra
    assert "yaml" in declared["dev"]  # the card tests read its front matter


def test_the_suite_collects_on_a_core_and_dev_install(tmp_path):
    dev = set(extras()["dev"])
    blocked = {m for x, mods in extras().items() if x != "dev" for m in mods} - dev
    assert {"torch", "transformers", "sklearn", "matplotlib", "ai2thor"} <= blocked
    (tmp_path / "sitecustomize.py").write_text(_blocker(blocked))
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{ROOT}")
    r = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                        "tests"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    lines = r.stdout.splitlines()
    assert not [s for s in lines if s.startswith("ERROR")], r.stdout[-4000:]
    # the trainer's torch-free tests are still collected, and its torch modules skip naming the extra
    assert any(s.startswith("tests/qagen/train/test_options.py::") for s in lines)
    assert any("needs the train extra" in s for s in lines), r.stdout[-4000:]
