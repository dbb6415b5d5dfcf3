"""The folders are the pipeline: every import of qagen/ and replay/ runs from a later stage to an
earlier one (or to the plumbing below them all), never back, and no file imports itself through
others. Read from the source (every import statement, those inside functions too), so that an
import added in a function that the tests never call is still held to the rule."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# Lowest first. A module may import its own stage and any stage of a lower rank; the stages of
# one rank (the viewer and the trainer) do not import each other.
STAGES = [
    ("qagen.plumbing", 0),
    ("qagen.sources", 1),
    ("replay", 2),
    ("qagen.corpus", 3),
    ("qagen.release", 4),
    ("qagen.show", 5),
    ("qagen.train", 5),
    ("qagen.cli", 6),
    ("qagen", 6),  # the package's lazy entry points (qagen.build, ...)
]
TOP_LEVEL_MAX = 15


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in ("qagen", "replay"):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = f
    return out


def _imports(name: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """The modules of ours that ``name`` imports (``from pkg import mod`` counts as ``pkg.mod``)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                pkg = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
                base = ".".join(pkg[: len(pkg) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            subs = {f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in mods}
            out |= subs
            if len(subs) < len(node.names) and base in mods:
                out.add(base)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name in mods}
    out.discard(name)
    return out


def _stage(name: str) -> tuple[str, int]:
    return next((s, r) for s, r in STAGES if name == s or name.startswith(s + "."))


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: _imports(m, p, mods) for m, p in mods.items()}


def test_imports_run_down_the_stages():
    wrong = []
    for m, deps in _graph().items():
        (s, r) = _stage(m)
        for d in deps:
            (ds, dr) = _stage(d)
            if dr > r or (dr == r and ds != s):
                wrong.append(f"{m} ({s}) imports {d} ({ds})")
    assert not wrong, "\n".join(sorted(wrong))


def test_no_import_cycle_between_files():
    graph, state, cycles = _graph(), {}, []

    def visit(m: str, path: list[str]) -> None:
        state[m] = "open"
        for d in sorted(graph[m]):
            if state.get(d) == "open":
                cycles.append(" -> ".join(path[path.index(d):] + [d]))
            elif d not in state:
                visit(d, [*path, d])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, "\n".join(cycles)


def test_replay_imports_only_the_plumbing_and_sources_of_qagen():
    graph = _graph()
    below = ("qagen.plumbing", "qagen.sources")
    wrong = {f"{m} -> {d}" for m, deps in graph.items() if m.startswith("replay")
             for d in deps if d.startswith("qagen") and _stage(d)[0] not in below}
    assert not wrong, sorted(wrong)


def test_the_rule_sees_a_violation(tmp_path):
    # the checker itself: a plumbing module importing the corpus is caught
    mods = _modules()
    f = tmp_path / "bad.py"
    f.write_text("def f():\n    from qagen.corpus.build import build\n")
    deps = _imports("qagen.plumbing.bad", f, {**mods, "qagen.plumbing.bad": f})
    assert deps == {"qagen.corpus.build"}
    assert _stage("qagen.corpus.build")[1] > _stage("qagen.plumbing.bad")[1]


def test_at_most_fifteen_top_level_modules():
    top = sorted(p.name for p in (ROOT / "qagen").glob("*.py"))
    assert len(top) <= TOP_LEVEL_MAX, top


def _python(code: str) -> None:
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_plumbing_import_loads_no_stage_and_no_arrow():
    _python("import sys, qagen.errors, qagen.plumbing.errors, qagen.plumbing.text; "
            "bad = sorted(m for m in sys.modules if m == 'pyarrow' or m.startswith(('qagen.corpus', "
            "'qagen.release', 'qagen.sources', 'replay'))); print(bad); assert not bad")


def test_the_entry_points_are_the_functions():
    _python("import qagen, inspect; "
            "assert all(inspect.isfunction(getattr(qagen, n)) for n in ('build', 'generate', 'validate', "
            "'load_split')); from qagen import build; assert build.__module__ == 'qagen.corpus.build'")


def test_old_module_paths_import_as_the_new_modules():
    from qagen import _MOVED

    assert all((ROOT / Path(*new.split("."))).with_suffix(".py").is_file()
               or (ROOT / Path(*new.split(".")) / "__init__.py").is_file() for new in _MOVED.values())
    _python("import sys, warnings\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            "    import qagen.errors, qagen.questions.base\n"
            "    from qagen.audit import audit\n"
            "import qagen.plumbing.errors as e, qagen.corpus.questions.base as b, qagen\n"
            "assert qagen.errors is e and qagen.questions.base is b\n"
            "assert audit.__module__ == 'qagen.release.audit'\n"
            "assert e.__spec__.name == 'qagen.plumbing.errors' and b.__spec__.name == b.__name__\n"
            "assert [str(x.message) for x in w][:1] == ['qagen.errors is now qagen.plumbing.errors']\n"
            "assert callable(qagen.build)\n"
            "from qagen.show import show_episode\n")


def test_the_project_uses_the_new_paths():
    from qagen import _MOVED

    old = []
    for folder in ("qagen", "replay", "tests", "benchmarks", "scripts"):
        for f in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(f.read_text())):
                names = ([node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level
                         else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
                old += [f"{f.relative_to(ROOT)}: {n}" for n in names
                        if n.startswith("qagen.") and n.split(".")[1] in _MOVED]
    assert not old, old
