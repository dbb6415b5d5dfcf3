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
# one rank (the viewer and the trainer) do not import each other. Scoring reads the release and
# the trainer scores with it, so evaluate sits between them.
STAGES = [
    ("qagen.plumbing", 0),
    ("qagen.sources", 1),
    ("replay", 2),
    ("qagen.corpus", 3),
    ("qagen.release", 4),
    ("qagen.evaluate", 5),
    ("qagen.show", 6),
    ("qagen.train", 6),
    ("qagen.cli", 7),
    ("qagen", 7),  # the package's lazy entry points (qagen.build, ...)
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


# A source's own module: read only by ingest (through the registry) and the other source modules,
# so that nothing after qagen.sources knows which source ran.
SOURCE_MODULES = ("qagen.sources.alfred",)


def _source_imports(graph: dict[str, set[str]]) -> set[str]:
    """``module -> source module`` for each module after qagen.sources that imports one."""
    rank = _stage("qagen.sources")[1]
    return {f"{m} -> {d}" for m, deps in graph.items() if _stage(m)[1] > rank
            for d in deps if d in SOURCE_MODULES}


def test_no_module_after_the_sources_imports_a_source():
    assert not _source_imports(_graph()), sorted(_source_imports(_graph()))


def test_the_source_rule_sees_a_violation(tmp_path):
    # a later stage importing ALFRED's module, even inside a function, is caught
    mods = _modules()
    assert set(SOURCE_MODULES) <= set(mods)
    f = tmp_path / "bad.py"
    f.write_text("def f():\n    from qagen.sources.alfred import AlfredSource\n")
    graph = {"qagen.show.bad": _imports("qagen.show.bad", f, {**mods, "qagen.show.bad": f})}
    assert _source_imports(graph) == {"qagen.show.bad -> qagen.sources.alfred"}
    f.write_text("from qagen.sources import alfred\n")
    graph = {"replay.bad": _imports("replay.bad", f, {**mods, "replay.bad": f})}
    assert _source_imports(graph) == {"replay.bad -> qagen.sources.alfred"}


def test_at_most_fifteen_top_level_modules():
    top = sorted(p.name for p in (ROOT / "qagen").glob("*.py"))
    assert len(top) <= TOP_LEVEL_MAX, top


def _python(code: str) -> None:
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_plumbing_import_loads_no_stage_and_no_arrow():
    _python("import sys, qagen.plumbing.errors, qagen.plumbing.text; "
            "bad = sorted(m for m in sys.modules if m == 'pyarrow' or m.startswith(('qagen.corpus', "
            "'qagen.release', 'qagen.sources', 'replay'))); print(bad); assert not bad")


def test_the_entry_points_are_the_functions():
    _python("import qagen, inspect; "
            "assert all(inspect.isfunction(getattr(qagen, n)) for n in ('build', 'generate', 'validate', "
            "'load_split')); from qagen import build; assert build.__module__ == 'qagen.corpus.build'")


def test_importing_qagen_installs_no_import_hook():
    # the modules have one path each: importing the package adds no finder, and a path from before
    # the stage folders is simply not there
    _python("import sys, importlib.util; before = list(sys.meta_path); import qagen, qagen.show; "
            "assert sys.meta_path == before, sys.meta_path; "
            "assert importlib.util.find_spec('qagen.errors') is None; "
            "assert importlib.util.find_spec('qagen.prior_fit') is None; "
            "assert not hasattr(qagen.show, 'show_episode')")


def test_every_import_of_ours_names_a_module_that_exists():
    # an import inside a function runs only when it is called: read them all from the source
    mods = _modules()
    missing = []
    for folder in ("qagen", "replay", "tests", "benchmarks", "scripts"):
        for f in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(f.read_text())):
                names = ([node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level
                         else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
                missing += [f"{f.relative_to(ROOT)}: {n}" for n in names
                            if n.split(".")[0] in ("qagen", "replay") and n not in mods]
    assert not missing, missing
