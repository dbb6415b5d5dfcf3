"""Skip a test module when an optional extra of pyproject.toml is not installed, naming the extra.

A module that needs an extra calls ``need("train")`` before importing what the extra provides, so
a core + dev install collects the whole suite and runs every test that needs nothing more. The
extras are read from pyproject.toml, so the skip reason names the install that brings them.
"""

from __future__ import annotations

import importlib
import re
import tomllib
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# Distributions whose import name is not their name with "-" as "_".
IMPORT_NAME = {"scikit-learn": "sklearn", "pyyaml": "yaml", "werkzeug": "werkzeug", "flask": "flask"}


@cache
def extras() -> dict[str, tuple[str, ...]]:
    """Each extra's distributions, as their import names."""
    table = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    out = {}
    for extra, reqs in table.items():
        names = [re.split(r"[\s<>=!~;\[]", r, maxsplit=1)[0].lower() for r in reqs]
        out[extra] = tuple(IMPORT_NAME.get(n, n.replace("-", "_")) for n in names)
    return out


def missing(extra: str) -> list[str]:
    """The import names of ``extra`` that do not import here."""
    out = []
    for mod in extras()[extra]:
        try:
            importlib.import_module(mod)
        except ImportError:
            out.append(mod)
    return out


def need(*names: str) -> None:
    """Skip the calling module (or test) unless every named extra is installed."""
    for extra in names:
        gone = missing(extra)
        if gone:
            pytest.skip(f"needs the {extra} extra (pip install -e '.[{extra}]'; missing {', '.join(gone)})",
                        allow_module_level=True)
