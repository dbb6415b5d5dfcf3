"""Modules stay small enough to read in one sitting: no file of qagen/, replay/, benchmarks/ or
scripts/ over MAX_MODULE_LINES lines, and no function (or method) over MAX_FUNCTION_LINES lines,
counted from the source with ``ast`` (a decorator line is not counted, a docstring is). ALLOWED
names each offender that is still waiting to be split, with its size when it was listed; it should
only shrink, and a name on it that is no longer too big fails too, so that the list stays true."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = ("qagen", "replay", "benchmarks", "scripts")
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80

# Offenders still to be split: "path" for a module, "path:function" for a function; the number is
# its size when listed, for the reader (the test checks only that each is still over its limit).
ALLOWED: dict[str, int] = {}


def offenders(
    root: Path = ROOT, folders=FOLDERS, max_module=MAX_MODULE_LINES, max_function=MAX_FUNCTION_LINES
) -> dict[str, int]:
    """Every module over ``max_module`` lines and every function over ``max_function``, by name."""
    out: dict[str, int] = {}
    for folder in folders:
        for path in sorted((root / folder).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            src = path.read_text()
            n = len(src.splitlines())
            if n > max_module:
                out[rel] = n
            for node in ast.walk(ast.parse(src)):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    length = node.end_lineno - node.lineno + 1
                    if length > max_function:
                        # Two functions of one name in a file (methods of two classes) keep the larger.
                        key = f"{rel}:{node.name}"
                        out[key] = max(out.get(key, 0), length)
    return out


def test_no_module_or_function_over_its_limit_unless_allowed():
    found = offenders()
    new = {k: v for k, v in found.items() if k not in ALLOWED}
    assert not new, f"split these (or, for a good reason, list them in ALLOWED): {new}"


def test_allowed_lists_only_real_offenders():
    found = offenders()
    stale = sorted(k for k in ALLOWED if k not in found)
    assert not stale, f"no longer over the limit, drop from ALLOWED: {stale}"


def test_checker_catches_a_long_module_and_a_long_function(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    body = "\n".join(f"    x{i} = {i}" for i in range(5))
    (pkg / "short.py").write_text("def f():\n    return 1\n")
    (pkg / "long.py").write_text(f"def g():\n{body}\n\n\ndef h():\n    return 2\n")
    found = offenders(tmp_path, ("pkg",), max_module=8, max_function=5)
    # g spans 6 lines (def + 5), the file 10: both over; f and h are short.
    assert found == {"pkg/long.py": 10, "pkg/long.py:g": 6}


def lines_of(folder: Path) -> int:
    """The lines of every module under ``folder``."""
    return sum(len(p.read_text().splitlines()) for p in folder.rglob("*.py"))


def test_the_release_checks_weigh_no_more_than_the_corpus_they_check():
    # qagen/release/ validates, audits, describes (the card) and counts a release; the corpus
    # code makes it. Scoring a model (qagen/evaluate/) reads a release and is its own stage.
    release, corpus = lines_of(ROOT / "qagen" / "release"), lines_of(ROOT / "qagen" / "corpus")
    assert 0 < release <= corpus, f"qagen/release/ {release} lines against qagen/corpus/ {corpus}"


def test_the_card_is_two_modules_and_its_words_are_a_template():
    card = sorted(p.name for p in (ROOT / "qagen" / "release").glob("card*.py"))
    assert 1 <= len(card) <= 2, card
    assert (ROOT / "qagen" / "templates" / "card.md").is_file()


def test_lines_of_counts_every_module_below(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "x.py").write_text("1\n2\n")
    (tmp_path / "y.py").write_text("3\n")
    (tmp_path / "notes.md").write_text("4\n5\n6\n")
    assert lines_of(tmp_path) == 3
