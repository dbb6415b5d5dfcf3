"""``qagen score``: grade a predictions file against a release like the paper's tables."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from .app import app

EXIT_PROBLEMS = 3


@app.command(short_help="Score predictions (question_id, prediction) against a release.")
def score(
    predictions: Path = typer.Argument(..., help="predictions: .jsonl, .csv or .parquet with question_id, "
                                       "prediction (and, for ood questions, column: seen | unseen; "
                                       "recommended: question and release, from the prompt line)"),
    release: Path = typer.Option(..., help="release folder (shards + manifest.json + audit.json)"),
    splits: str = typer.Option(None, help="comma-separated splits expected in full (default: every split "
                               "the predictions touch)"),
    subset: str = typer.Option(None, help="score only this named subset of the release"),
    out: Path = typer.Option(None, help="also write <out>/score.json and <out>/score.md"),
    as_json: bool = typer.Option(False, "--json", help="print the report as JSON instead of Markdown"),
) -> None:
    """Score predictions like the paper's Tables 1, 2 and 4, with the release's baselines beside.

    Each question of a scored split is expected once; missing, duplicate (the first counts) and
    unknown ids are each reported in one line on stderr, and a partial submission is scored on
    what it covers. Predictions that carry another release's fingerprint (release) or another
    question under an id (question), as those of `qagen prompts` do, are refused in one line
    and nothing is scored. Exit status: 0 every expected question scored once and no unknown id;
    3 scored, but some ids were missing, duplicate or unknown; 1 unreadable input, predictions
    for another release, or no prediction naming a question of the release; 2 a wrong option.
    Predictions of the rows of a config the release carries (releases/v7/extended) are scored
    beside the others when any is given, in categories of their own. Exact match needs the core
    alone; ROUGE and BLEU of the summaries the score extra.

    \b
    Example:
      qagen score preds.jsonl --release releases/v7 --out build/score
      qagen score ext.jsonl --release releases/v7/extended
    """
    from qagen.evaluate.score import problem_lines, score_file
    from qagen.evaluate.score_report import render_markdown
    from qagen.plumbing.errors import parse_splits
    from qagen.plumbing.fileio import write_bytes, write_json
    from qagen.plumbing.schema import OOD_SPLIT, QA_SPLITS

    chosen = parse_splits(splits, (*QA_SPLITS, OOD_SPLIT)) if splits else None
    report = score_file(predictions, release, splits=chosen, subset=subset)
    md = render_markdown(report)
    if out is not None:
        write_json(out / "score.json", report)
        write_bytes(out / "score.md", md.encode())
    typer.echo(json.dumps(report, indent=2, sort_keys=True) if as_json else md)
    lines = problem_lines(report)
    for line in lines:
        typer.echo(line, err=True)
    if not report.get("origin_checked", True):
        typer.echo("note: no prediction carries its question or release fingerprint, so nothing shows "
                   f"they were made for {release}; write them from `qagen prompts` records", err=True)
    if report.get("missing_metrics"):  # a note, not a problem of the predictions
        typer.echo(f"note: no {' or '.join(m.upper() for m in report['missing_metrics'])} of the summaries: "
                   "they need the score extra (pip install 'qagen[score]')", err=True)
    if out is not None:
        typer.echo(f"wrote {out / 'score.json'} and {out / 'score.md'}", err=True)
    if lines:
        raise typer.Exit(EXIT_PROBLEMS)
