"""docs/extending.md names files, tests and code that exist: a recipe whose example moved is
caught here, not by the next maintainer who follows it."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "extending.md").read_text()


def test_every_file_and_test_it_names_exists():
    paths = re.findall(r"`((?:qagen|tests|scripts|docs)/[\w/.-]+?)(?:::(\w+))?`", DOC)
    assert len(paths) >= 8
    for path, test in paths:
        assert (ROOT / path).exists(), path
        if test:
            assert f"def {test}(" in (ROOT / path).read_text(), (path, test)
    for name in re.findall(r"`(test_\w+)`", DOC):  # tests named alone live in a file the doc names
        assert any(f"def {name}(" in (ROOT / p).read_text() for p, _ in paths if p.endswith(".py")), name


def test_every_name_it_cites_imports():
    names = set(re.findall(r"`(qagen(?:\.\w+)+)", DOC))
    assert len(names) >= 6
    for dotted in sorted(names):
        parts = dotted.split(".")
        for i in range(len(parts), 0, -1):  # the longest importable module, then attributes
            try:
                obj = importlib.import_module(".".join(parts[:i]))
            except ModuleNotFoundError:
                continue
            for attr in parts[i:]:
                assert hasattr(obj, attr), dotted
                obj = getattr(obj, attr)
            break
        else:
            raise AssertionError(f"{dotted}: no such module")
