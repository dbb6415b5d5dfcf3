"""``qagen validate``: check a release against its schemas, checksums and rules (and its sources)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from .app import app


@app.command(short_help="Check a release: schemas, checksums, rules; re-derive answers.")
def validate(
    path: Path = typer.Argument(..., help="release folder (manifest.json + shards)"),
    source: str = typer.Option(None, help="episode source the release was built from (alfred:PATH, "
                                          "plain:PATH or a path), to re-derive every answer (with --replay)"),
    alfred: Path = typer.Option(None, help="ALFRED data, to re-derive every answer (with --replay): the same "
                                           "as --source alfred:PATH"),
    replay: Path = typer.Option(None, help="replay folder the release was built from, to re-derive answers"),
    as_json: bool = typer.Option(False, "--json", help="print the report as JSON"),
    workers: int = typer.Option(None, min=1, help="processes re-deriving answers (default: one per core)"),
) -> None:
    """Check the manifest, every shard and every row; with the sources, re-derive every answer.

    Every config the release carries (releases/v7/extended) is validated too.
    Exit 0 only when everything holds.

    \b
    Example:
      qagen validate releases/v7 --alfred ../shared/alfred --replay build/replay
      qagen validate releases/v7/extended --replay build/replay
    """
    from qagen.plumbing.errors import DataError, check_parquet
    from qagen.release.validate import validate as run_validate
    from qagen.sources.registry import one_source, source_path

    if not path.is_dir():
        raise DataError(f"{path}: no such release folder")
    if replay is not None:  # the sources are checked before the release is read
        if not replay.is_dir():
            raise DataError(f"--replay {replay}: no such folder")
        for folder in ("states", "scenes", "episodes"):
            for p in sorted((replay / folder).glob("*.parquet")):
                check_parquet(p)
    chosen = one_source(source, alfred)
    where = source_path(chosen)
    if where is not None and not where.exists():
        raise DataError(f"{'--alfred' if alfred is not None else '--source'} {where}: no such file or folder")
    report = run_validate(path, alfred=chosen, replay=replay, workers=workers)
    typer.echo(json.dumps(report.to_json(), indent=2) if as_json else report.text())
    if not report.ok:
        raise typer.Exit(1)
