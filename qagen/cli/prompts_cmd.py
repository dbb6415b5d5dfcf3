"""``qagen prompts``: a release's questions as text prompts (the episode written out), and the
readers that answer them: the reference rule, or a local Hugging Face model (train extra)."""

from __future__ import annotations

from pathlib import Path

import typer

from qagen.plumbing.cli import need_extra

from .app import app


@app.command(short_help="Questions as text prompts with the episode written out; optionally answer them.")
def prompts(
    release: Path = typer.Option(..., help="release folder (shards + manifest.json)"),
    split: str = typer.Option(..., help="train | valid_seen | valid_unseen"),
    replay: Path = typer.Option(None, help="replay tables (states/, episodes/): the episode text's source "
                                "for a release without an episodes config (before generator 5); "
                                "not read where the release has one"),
    out: Path = typer.Option(..., help="prompts file to write (JSON Lines)"),
    blind: bool = typer.Option(False, "--blind", help="the question alone, no episode text"),
    ood: bool = typer.Option(True, "--ood/--no-ood", help="add the ood questions, each beside an episode"),
    rule: bool = typer.Option(False, "--rule", help="answer with the reference rule (looks the answer up "
                              "in the episode text)"),
    model: Path = typer.Option(None, help="answer with this local Hugging Face model folder (causal or "
                               "seq2seq; train extra)"),
    predictions: Path = typer.Option(None, help="predictions file the reader writes (JSON Lines; default: "
                                     "<out> with .predictions.jsonl)"),
    seed: int = typer.Option(0, help="picks each type's worked example from the train split"),
    limit: int = typer.Option(None, help="only the first N prompts"),
    batch_size: int = typer.Option(8, help="prompts per model batch"),
    max_new_tokens: int = typer.Option(32, help="tokens a model may write per answer"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output"),
) -> None:
    """Write one JSON object per question: the episode as text (what the robot saw and did per
    plan step, from the release's episodes config; never the plan's text), the question, its
    type's answer format with a worked example from train, and the release's fingerprint. With
    --rule or --model, also answer every prompt into a predictions file for `qagen score` (each
    prediction carries its question and the fingerprint, so it cannot be scored against another
    release).

    \b
    Example:
      qagen prompts --release releases/v7 --split valid_seen \\
          --out build/prompts/valid_seen.jsonl --rule
      qagen score build/prompts/valid_seen.predictions.jsonl --release releases/v7
    """
    from qagen.evaluate.prompts import prompt_records, write_jsonl
    from qagen.plumbing.errors import UsageError

    if rule and model is not None:
        raise UsageError("--rule and --model: choose one reader")
    if model is not None:
        need_extra("train")
    records = prompt_records(release, replay, split, blind=blind, ood=ood, seed=seed)
    if limit is not None:
        records = records[:limit]
    write_jsonl(out, records)
    typer.echo(f"wrote {len(records):,} prompts to {out}", err=True)
    if not (rule or model is not None):
        return
    if rule:
        from qagen.evaluate.readers import read
        from qagen.release.configs import release_types

        with release_types(release):  # the types of the release's config (its extended types)
            preds = read(records)
    else:
        from qagen.evaluate.readers import prediction
        from qagen.train.hf_reader import model_answers

        answers = model_answers(model, [r["prompt"] for r in records], batch_size=batch_size,
                                max_new_tokens=max_new_tokens, progress=not quiet)
        preds = [prediction(r, a) for r, a in zip(records, answers, strict=True)]
    target = predictions or out.with_name(out.name.removesuffix(".jsonl") + ".predictions.jsonl")
    write_jsonl(target, preds)
    typer.echo(f"wrote {len(preds):,} predictions to {target}", err=True)
