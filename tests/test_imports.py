"""Every module of qagen/ and replay/ imports on its own, as a user's first import: an import
cycle shows only in the order that starts it (``from replay.tables import STATES_SCHEMA`` in a
fresh interpreter raised ImportError while ``import qagen`` first hid it)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from .extras import extras, missing

ROOT = Path(__file__).resolve().parent.parent
RUNS_ON_IMPORT = {"qagen.cli.__main__"}  # `python -m qagen.cli`: importing it runs the CLI

# Each module in a child forked from an interpreter that has loaded the heavy third-party
# packages (once, shared) but none of ours, so every child meets our modules fresh.
CHILD = """
import os, sys, importlib
for lib in ("numpy", "pandas", "pyarrow.parquet", "pyarrow.compute", "msgspec", "typer", "tqdm",
            "jsonschema", "torch", "transformers.models.t5.modeling_t5", "matplotlib.pyplot"):
    try:
        importlib.import_module(lib)
    except ImportError:  # an extra not installed: the modules that need it fail alike either way
        pass
cores, running, failed = len(os.sched_getaffinity(0)), {}, []


def reap():
    pid, status = os.wait()
    name = running.pop(pid)
    if status:
        failed.append(name)


for name in sys.argv[1:]:
    if len(running) >= cores:  # a child per core at a time
        reap()
    pid = os.fork()
    if pid == 0:
        try:
            importlib.import_module(name)
        except BaseException as e:
            gone = e.name if isinstance(e, ModuleNotFoundError) else ""
            print(f"{name}\t{gone}\t{type(e).__name__}: {e}", flush=True)
            os._exit(1)
        os._exit(0)
    running[pid] = name
while running:
    reap()
sys.exit(1 if failed else 0)
"""


def _modules() -> list[str]:
    out = []
    for pkg in ("qagen", "replay"):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            name = ".".join(parts)
            if name not in RUNS_ON_IMPORT:
                out.append(name)
    return out


def _extra_of(module: str | None) -> str | None:
    """The extra, not installed here, whose distribution ``module`` (a top-level import name) is."""
    top = (module or "").split(".")[0]
    return next((x for x, mods in extras().items() if top in mods and top in missing(x)), None)


def test_every_module_imports_first():
    """A module that fails only because an extra is not installed here (qagen.train without the
    train extra) is left out and named in a skip; any other failure fails the test."""
    mods = _modules()
    assert "replay.tables" in mods and "qagen.corpus.questions.base" in mods
    r = subprocess.run([sys.executable, "-c", CHILD, *mods], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    failed = [line.split("\t") for line in r.stdout.splitlines() if line.count("\t") == 2]
    excused = {name: _extra_of(gone) for name, gone, _ in failed if _extra_of(gone)}
    wrong = [f"{name}: {why}" for name, _, why in failed if name not in excused]
    assert not wrong, "\n".join(wrong) + r.stderr
    assert r.returncode == (1 if excused else 0), r.stdout + r.stderr
    if excused:
        by_extra = sorted({(x, n) for n, x in excused.items()})
        names = {x: [n for y, n in by_extra if y == x] for x, _ in by_extra}
        pytest.skip(f"{len(mods) - len(excused)} of {len(mods)} modules import; not tried without their "
                    + "; ".join(f"{x} extra: {', '.join(ns)}" for x, ns in names.items()))
