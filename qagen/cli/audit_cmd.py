"""``qagen audit``: text-only baselines per qtype — how much of the corpus can be guessed blind."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from qagen.plumbing.cli import need_extra

from .app import app


@app.command(short_help="Text-only baselines: how much of a release can be guessed blind.")
def audit(
    release: Path = typer.Argument(..., help="release folder (shards + manifest.json)"),
    train_split: str = typer.Option("train", help="split the baselines are fitted on"),
    eval_splits: str = typer.Option("valid_seen,valid_unseen", help="comma-separated splits to score"),
    as_json: bool = typer.Option(False, "--json", help="print the result as JSON instead of Markdown"),
    write_card: bool = typer.Option(
        False, "--write-card", help="write <release>/audit.json (and each config's, e.g. "
        "<release>/extended/audit.json) and regenerate <release>/README.md"
    ),
    check: bool = typer.Option(
        False, help="exit 1 when a type misses its target without a documented reason"
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output"),
    workers: int = typer.Option(None, min=1, help="processes auditing the types (default: one per core; "
                                "the same result for any)"),
) -> None:
    """Fit text-only baselines on the train split and report accuracy per qtype and split.

    Beside them, the context, metadata and memory panels; exits 1 when a target that must hold
    (a baseline a model's inputs allow) is missed.

    \b
    Example:
      qagen audit releases/v7 --eval-splits valid_seen,valid_unseen --write-card
    """
    need_extra("audit")
    from qagen.plumbing import progress
    from qagen.release.audit import audit as run_audit
    from qagen.release.audit import audit_markdown

    progress.set_quiet(quiet)
    evals = [s for s in eval_splits.split(",") if s]
    if write_card:  # the release's audit.json and its configs' (the card reads both)
        from qagen.release.audit import write_audit
        from qagen.release.card import write_card as write_card_file

        result = write_audit(release, train_split, evals, progress=not quiet, workers=workers)
        write_card_file(release)
    else:
        result = run_audit(release, train_split, evals, progress=not quiet, workers=workers)
    typer.echo(json.dumps(result, indent=2, sort_keys=True) if as_json else audit_markdown(result))
    if write_card:
        typer.echo(f"wrote {release / 'audit.json'} and {release / 'README.md'}", err=True)
    over = [v for v in result.get("verdicts", []) if v["must_hold"] and not v["ok"]]
    if over:  # a baseline a model's inputs allow beats its target: the release leaks
        typer.echo(f"{len(over)} targets that must hold are missed (see the verdicts)", err=True)
        raise typer.Exit(1)
    if check and not result["passed"]:
        raise typer.Exit(1)
