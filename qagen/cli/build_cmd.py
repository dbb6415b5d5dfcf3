"""``qagen build``: the question corpus from an episode source's episodes and their replay tables."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from qagen.plumbing.cli import need_extra

from .app import app


@app.command(short_help="Generate the question corpus (Parquet shards + manifest).")
def build(
    source: str = typer.Option(None, help="episode source: alfred:PATH (ALFRED's archives or tree), "
                                          "plain:PATH (plain-format .jsonl episodes, README), or a path "
                                          "(default: ALFRED at $ALFRED_DATA, else ../shared/alfred)"),
    alfred: Path = typer.Option(None, help="ALFRED json_2.1.0 archives folder or unpacked tree (the same as "
                                           "--source alfred:PATH)"),
    replay: Path = typer.Option(..., help="replay folder (episodes/, states/, scenes/) made by `replay`"),
    out: Path = typer.Option(..., help="release folder to write (<split>/part-*.parquet, manifest.json); "
                                       "new or empty unless --force"),
    max_per_type: int = typer.Option(14, help="at most this many questions per type per episode (the yes/no "
                                              "types and object either/or: at most 10)"),
    seed: int = typer.Option(0, help="run seed (each episode is seeded from it and its id)"),
    splits: str = typer.Option(None, help="comma-separated QA splits (default: the source's: ALFRED's "
                                          "train,valid_seen,valid_unseen)"),
    priors: Path = typer.Option(None, help="reuse a saved priors.json (valid splits without train)"),
    holdout: Path = typer.Option(None, help="holdout file: drop summary rows of the episodes of one set"),
    holdout_set: int = typer.Option(None, help="id of the holdout set to apply"),
    ingest: bool = typer.Option(True, help="re-ingest the replay folder's episodes from the source when its "
                                           "files changed (--no-ingest: use them as they are)"),
    force: bool = typer.Option(False, help="replace a non-empty --out (written beside it, swapped in "
                                           "when finished)"),
    progress: bool = typer.Option(True, help="progress bars (off a terminal: one line per stage)"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output at all"),
    workers: int = typer.Option(0, help="worker processes (0: one per core); the output is the same for any"),
    executor: str = typer.Option("local", help="where generation runs: local processes or ray (same output)"),
    config: str = typer.Option("default", help="default: the nine types and the summaries; extended: the "
                                               "extended types into <out>/extended/ (needs --priors)"),
) -> None:
    """Generate the nine question types and two summaries for every usable episode, as Parquet shards.

    \b
    Example:
      qagen build --replay build/replay --out build/corpus --max-per-type 10
      qagen build --source plain:build/episodes.jsonl \\
          --replay build/replay-plain --out build/corpus-plain
      qagen build --config extended --replay build/replay --out build/corpus \\
          --priors releases/v7/priors.json
    """
    if config == "extended":
        from qagen.corpus.buildcheck import one_source

        # a named source is ingested again when it changed (as the nine's build); none: the
        # replay folder's episodes (and the frames ingest recorded) as they are
        named = one_source(source, alfred)
        _build_extended(replay, out, priors, splits, seed, force, quiet,
                        named if named is not None else False, workers or None, executor)
        return
    if config != "default":
        raise typer.BadParameter(f"unknown config {config!r}; expected default or extended",
                                 param_hint="--config")
    if executor == "ray":
        need_extra("ray")
    from qagen.corpus.buildcheck import check_build_inputs, one_source
    from qagen.plumbing import progress as prog

    chosen = one_source(source, alfred)
    # a wrong input is told before the build's own modules load (they take a second)
    check_build_inputs(replay, out, source=chosen if ingest else False, splits=splits,
                       max_per_type=max_per_type, priors=priors, holdout=holdout, holdout_set=holdout_set,
                       workers=workers or None, force=force)
    from qagen.corpus.build import build as run_build
    from qagen.plumbing.schema import OOD_SPLIT

    prog.set_quiet(quiet)
    t0 = time.perf_counter()
    # The build's own bars are drawn on a terminal only; in a log they would be megabytes of
    # carriage returns, so there it reports one line per split below.
    m = run_build(replay, out, source=chosen if ingest else False, splits=splits,
                  max_per_type=max_per_type, seed=seed, priors=priors, holdout=holdout,
                  holdout_set=holdout_set, progress=progress and prog.bars_on(), workers=workers or None,
                  force=force, executor=executor)
    for split, s in m["splits"].items():
        if split == OOD_SPLIT:  # a fixed list (qagen/data/ood.json), not drawn from episodes
            typer.echo(f"{split}: {s['rows']:,} fixed out-of-distribution questions (no episode)")
            continue
        typer.echo(f"{split}: {s['rows']:,} questions from {s['episodes']:,} episodes"
                   + (f" ({s['excluded']} excluded)" if s.get("excluded") else ""))
    typer.echo(f"wrote {out / 'manifest.json'} in {time.perf_counter() - t0:.1f} s")


def _build_extended(replay: Path, out: Path, priors: Path | None, splits: str | None, seed: int, force: bool,
                    quiet: bool, source, workers: int | None, executor: str) -> None:
    if priors is None:
        raise typer.BadParameter("the extended config draws from a release's priors.json: pass --priors",
                                 param_hint="--priors")
    from qagen.corpus.extended.build import SPLITS, build_extended

    t0 = time.perf_counter()
    m = build_extended(replay, out, priors=priors, splits=splits.split(",") if splits else SPLITS, seed=seed,
                       force=force, progress=not quiet, source=source, workers=workers, executor=executor)
    for split, s in m["splits"].items():
        typer.echo(f"{split}: {s['rows']:,} extended questions from {s['episodes']:,} episodes")
    typer.echo(f"wrote {out / 'extended' / 'manifest.json'} in {time.perf_counter() - t0:.1f} s")
