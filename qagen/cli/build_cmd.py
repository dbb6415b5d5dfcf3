"""``qagen build``: the question corpus from ALFRED episodes and their replay tables."""

from __future__ import annotations

from pathlib import Path

import typer

from .app import app


@app.command()
def build(
    alfred: Path = typer.Option(None, help="ALFRED json_2.1.0 archives folder or unpacked tree "
                                           "(default: $ALFRED_DATA, else ../shared/alfred)"),
    replay: Path = typer.Option(..., help="replay folder (episodes/, states/, scenes/) made by `replay`"),
    out: Path = typer.Option(..., help="release folder to write (<split>/part-*.parquet, manifest.json)"),
    max_per_type: int = typer.Option(10, help="at most this many questions per type per episode"),
    seed: int = typer.Option(0, help="run seed (each episode is seeded from it and its id)"),
    splits: str = typer.Option("train,valid_seen,valid_unseen", help="comma-separated QA splits"),
    priors: Path = typer.Option(None, help="reuse a saved priors.json (valid splits without train)"),
    holdout: Path = typer.Option(None, help="holdout file: drop summary rows of the episodes of one set"),
    holdout_set: int = typer.Option(None, help="id of the holdout set to apply"),
    ingest: bool = typer.Option(True, help="re-ingest the replay folder's episodes from ALFRED when its "
                                           "archives changed (--no-ingest: use them as they are)"),
    progress: bool = typer.Option(True, help="progress bars"),
    workers: int = typer.Option(0, help="worker processes (0: one per core); the output is the same for any"),
    executor: str = typer.Option("local", help="where generation runs: local processes or ray (same output)"),
) -> None:
    """Generate the nine question types and two summaries for every usable episode, as Parquet shards.

    Example: qagen build --replay build/replay --out build/corpus --max-per-type 10 --seed 0
    """
    from qagen.alfred import AlfredNotFound
    from qagen.build import BuildError
    from qagen.build import build as run_build
    from qagen.episode import EpisodeError
    from qagen.visibility import ReplayTablesMissing

    try:
        chosen = [s for s in splits.split(",") if s]
        m = run_build(replay, out, alfred=alfred if ingest else False, splits=chosen,
                      max_per_type=max_per_type, seed=seed, priors=priors, holdout=holdout,
                      holdout_set=holdout_set, progress=progress, workers=workers or None,
                      executor=executor)
    except (BuildError, ReplayTablesMissing, AlfredNotFound, EpisodeError, ValueError, OSError) as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(1) from e
    for split, s in m["splits"].items():
        typer.echo(f"{split}: {s['rows']:,} questions from {s['episodes']:,} episodes"
                   + (f" ({s['excluded']} excluded)" if s.get("excluded") else ""))
    typer.echo(f"wrote {out / 'manifest.json'}")
