"""``qagen stats``, ``qagen holdout``, ``qagen card``: the files of a release beside its shards."""

from __future__ import annotations

from pathlib import Path

import typer

from qagen.plumbing.cli import need_extra

from .app import app


@app.command(short_help="Rows per split x qtype, and the figure counts.png with --out.")
def stats(
    release: Path = typer.Argument(..., help="release folder (shards + manifest.json)"),
    out: Path | None = typer.Option(
        None, "--out", help="write the figure <out>/counts.png (without it nothing is written)"
    ),
) -> None:
    """Print rows per split x qtype; with --out, write the figure <out>/counts.png too.

    A release folder is written only when --out names it (make release: the release being made).

    \b
    Example:
      qagen stats releases/v7
      qagen stats releases/v7/extended --out build/stats
    """
    if out is not None:
        need_extra("stats")  # matplotlib draws the figure
    from qagen.release.stats import write_stats

    _, md = write_stats(release, out=out)
    typer.echo(md)
    if out is not None:
        typer.echo(f"wrote {out / 'counts.png'}")


@app.command(short_help="Write holdout.json: held-out object sets for zero-shot summaries.")
def holdout(
    release: Path = typer.Argument(..., help="release folder"),
    seed: int = typer.Option(0, help="seed of the draw"),
) -> None:
    """Write <release>/holdout.json: three held-out object sets for zero-shot summarization.

    \b
    Example:
      qagen holdout releases/v7 --seed 0
    """
    from qagen.release.holdout import write_holdout

    h = write_holdout(release, seed)
    for s in h["sets"]:
        eps = ", ".join(f"{k} {len(v)}" for k, v in s["episodes"].items())
        typer.echo(f"set {s['id']}: {', '.join(s['types'])}  (episodes: {eps})")
    typer.echo(f"wrote {release / 'holdout.json'}")


@app.command(short_help="Write the dataset card README.md of a release.")
def card(release: Path = typer.Argument(..., help="release folder")) -> None:
    """Write the dataset card <release>/README.md from the manifest, shards, holdout.json and audit.json.

    \b
    Example:
      qagen card releases/v7
    """
    from qagen.release.card import write_card

    path = write_card(release)
    typer.echo(f"wrote {path}")


@app.command(short_help="Write previous.json: what a new release's card compares with.")
def previous(
    release: Path = typer.Argument(..., help="the new release folder (previous.json is written there)"),
    older: Path = typer.Option(..., "--previous", help="the older release"),
    replay: Path = typer.Option(..., help="replay folder the new release was built from"),
) -> None:
    """Write <release>/previous.json: the older release's summary (generator, caps, rules, rows,
    audit baselines) and, per split and object qtype, its rows whose "yes" type is not surely seen
    or whose "no" type is not surely unseen in this replay. The card's "Changes since the previous
    release" is computed from it.

    \b
    Example:
      qagen previous releases/v7 --previous releases/v6 --replay build/replay
    """
    from qagen.release.previous import write_previous

    typer.echo(f"wrote {write_previous(release, older, replay)}")
