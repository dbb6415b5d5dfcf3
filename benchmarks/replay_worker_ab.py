"""The replay worker's function, a ref's code against this checkout's, in one process and in turn.

On a shared machine the same stage's CPU moves by a half from run to run (docs/benchmarks.md), so
`make bench`'s A/B cannot see a change of a tenth. Here the ref's ``replay`` package (exported
with ``git archive``, imported as ``replay_baseline``) and this checkout's run
``replay.worker.replay_chunk`` on the same chunks of an ingested split, a chunk each in turn
(which goes first alternates), so the machine's drift falls on both sides alike. Each side's CPU
is summed from ``time.process_time``; their states tables must be equal (a change that speeds
the worker must not change what it makes). Both import this checkout's ``qagen``: a ref whose
replay needs another qagen is not comparable this way.

    python benchmarks/replay_worker_ab.py --replay build/replay --baseline main [--split train]
        [--episodes 2048] [--rounds 2] [--alfred ../shared/alfred]
"""

from __future__ import annotations

import argparse
import importlib.util
import random
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.bench_stages import export_ref  # noqa: E402
from replay.run import CHUNK  # noqa: E402  (the replay's own chunk size)


def load_package(name: str, folder: Path) -> ModuleType:
    """The package in ``folder`` imported as ``name`` (its relative imports stay inside it)."""
    spec = importlib.util.spec_from_file_location(name, folder / "__init__.py",
                                                  submodule_search_locations=[str(folder)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _sub(package: ModuleType, name: str) -> ModuleType:
    return importlib.import_module(f"{package.__name__}.{name}")


def interleaved(sides: dict[str, tuple[ModuleType, ModuleType]], items: list[tuple], source,
                rounds: int = 2, chunk: int = CHUNK) -> dict[str, float]:
    """CPU ms an episode of each side's ``replay_chunk`` over ``items`` ((episode JSON, scene)),
    the sides (name → (its ``worker``, its ``run`` module)) taking each chunk in turn; raises
    AssertionError when their states tables differ."""
    scenes = sorted({s for _, s in items})
    for worker, run in sides.values():
        worker.init_worker("geometry", None, {}, {s: run.layout_of(source, s) for s in scenes})
        worker.replay_chunk(items[:chunk])  # imports and caches warm before the clock
    cpu = dict.fromkeys(sides, 0.0)
    names = list(sides)
    for r in range(rounds):
        for j, lo in enumerate(range(0, len(items), chunk)):
            tables = {}
            for name in (names if (j + r) % 2 == 0 else names[::-1]):
                t = time.process_time()
                tables[name] = sides[name][0].replay_chunk(items[lo:lo + chunk])[1]
                cpu[name] += time.process_time() - t
            first, *rest = tables.values()
            assert all(first.equals(t) for t in rest), f"chunk at {lo}: the states tables differ"
    return {name: 1e3 * v / (rounds * len(items)) for name, v in cpu.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--replay", type=Path, required=True, help="a replay folder with the split ingested")
    ap.add_argument("--baseline", required=True, help="git ref of the code to compare with")
    ap.add_argument("--split", default="train")
    ap.add_argument("--episodes", type=int, default=2048, help="a seeded sample of the split (0: all)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--alfred", default=None, help="ALFRED (the scene layouts; else $ALFRED_DATA)")
    args = ap.parse_args(argv)
    from qagen.sources.ingest import read_episodes
    from qagen.sources.registry import open_source

    rows = [r for r in read_episodes(args.replay, args.split) if r.status == "ok"]
    random.Random(0).shuffle(rows)
    items = [(r.episode, r.scene) for r in (rows[:args.episodes] if args.episodes else rows)]
    with tempfile.TemporaryDirectory() as tmp:
        commit = export_ref(ROOT, args.baseline, Path(tmp) / "ref")
        base = load_package("replay_baseline", Path(tmp) / "ref" / "replay")
        import replay.run
        import replay.worker

        sides = {"before": (_sub(base, "worker"), _sub(base, "run")), "after": (replay.worker, replay.run)}
        ms = interleaved(sides, items, open_source(args.alfred), rounds=args.rounds)
    print(f"replay worker, {len(items)} {args.split} episodes x {args.rounds}, chunks in turn: "
          f"before ({args.baseline} = {commit[:7]}) {ms['before']:.3f} ms an episode, after "
          f"{ms['after']:.3f}; after / before {ms['after'] / ms['before']:.3f}; the same states tables")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
