"""``qagen train`` and ``qagen eval``: the bridge + T5 trainer (needs the ``train`` extra).

torch and transformers are imported inside the commands, so ``qagen --help`` and every other
command work without them.
"""

from __future__ import annotations

from pathlib import Path

import typer

from qagen.plumbing.cli import need_extra

from .app import app

_DOMAIN_ERRORS = (OSError, ValueError, LookupError, RuntimeError)


def _per_qtype(text: str | None) -> dict[str, int] | None:
    """``"simple_just_before=2,complex_just_after=2"`` → {qtype: n} (None: no overrides)."""
    if not text:
        return None
    out = {}
    for part in (p for p in text.split(",") if p):
        q, sep, n = part.partition("=")
        if not sep or not n.strip().isdigit():
            raise typer.BadParameter(f"{part!r}: expected qtype=N", param_hint="--questions-per-qtype")
        out[q.strip()] = int(n)
    return out


@app.command(short_help="Train the bridge network + T5 on a release (train extra).")
def train(
    release: Path = typer.Option(..., help="release folder (shards + manifest.json)"),
    out: Path = typer.Option(..., help="run folder: checkpoints/, config.json, history.json"),
    features: str = typer.Option(
        "symbolic",
        help="symbolic | symbolic_tokens (the same, as words) | blind | precomputed | "
        "scene (room type + scene id only)",
    ),
    model: str = typer.Option(
        "tiny", help="tiny | t5-small-config | t5-base-config (random init) or a local path"
    ),
    replay: Path = typer.Option(None, help="replay tables (states/<split>.parquet), for symbolic features"),
    features_dir: Path = typer.Option(None, help="precomputed features: <dir>/<split>/<episode_id>.pt"),
    blind_base: str = typer.Option("symbolic", help="kind whose frame shape blind copies"),
    questions: str = typer.Option(
        "static", help="static (shards) | online (qagen.generate; reads --replay)"
    ),
    epochs: int = typer.Option(10),
    batch_size: int = typer.Option(32),
    lr: float = typer.Option(1e-3, help="Adam learning rate (1e-4 suits pretrained t5-base)"),
    seed: int = typer.Option(0),
    max_episodes: int = typer.Option(None, help="train on a seeded sample of this many episodes"),
    max_frames: int = typer.Option(32, help="cap on frames per episode (window pooling beyond it)"),
    questions_per_type: int = typer.Option(1, help="questions of each type per episode per epoch"),
    train_qtypes: str = typer.Option(None, help="comma-separated qtypes to train on (default: all)"),
    holdout_set: int = typer.Option(None, help="zero-shot: holdout set id in <release>/holdout.json"),
    holdout_qa: str = typer.Option(
        "keep", help="QA rows of held-out train episodes: keep | drop | temporal | nontemporal (only those)"
    ),
    holdout_file: Path = typer.Option(None, help="holdout sets file (default: <release>/holdout.json)"),
    questions_per_qtype: str = typer.Option(
        None, help="per-qtype overrides of --questions-per-type, e.g. simple_just_before=2"
    ),
    shuffle_examples: bool = typer.Option(False, help="shuffle each epoch's examples across episodes"),
    length_group_batches: int = typer.Option(
        0, help="after shuffling, order by length within runs of this many batches (0: off)"
    ),
    warmup_steps: int = typer.Option(0, help="linear learning-rate warmup over this many optimizer steps"),
    tied_qk_init: float = typer.Option(
        0.0, help="start the encoder's query projections as this times its key projections (symbolic "
                  "words: 1.0, the benchmark's protocol)"
    ),
    threads: int = typer.Option(None, help="torch threads"),
    resume: bool = typer.Option(False, help="continue from <out>/checkpoints/last.json"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output (off a terminal: a line "
                               "per epoch)"),
) -> None:
    """Train the bridge network + T5 on a release's train split; one checkpoint per epoch.

    \b
    Example:
      qagen train --release releases/v1 --replay build/replay \\
          --features symbolic --out runs/sym
    """
    need_extra("train")
    from qagen.plumbing import progress
    from qagen.train.config import TrainConfig
    from qagen.train.trainer import train as run_train

    progress.set_quiet(quiet)

    try:
        cfg = TrainConfig(
            release=str(release),
            out=str(out),
            replay=str(replay) if replay else None,
            features=features,
            features_dir=str(features_dir) if features_dir else None,
            blind_base=blind_base,
            model=model,
            questions=questions,
            epochs=epochs,
            batch_size=batch_size,
            lr=lr,
            seed=seed,
            max_episodes=max_episodes,
            max_frames=max_frames,
            questions_per_type=questions_per_type,
            train_qtypes=tuple(q for q in train_qtypes.split(",") if q) if train_qtypes else None,
            holdout_set=holdout_set,
            holdout_qa=holdout_qa,
            holdout_file=str(holdout_file) if holdout_file else None,
            questions_per_qtype=_per_qtype(questions_per_qtype),
            shuffle_examples=shuffle_examples,
            length_group_batches=length_group_batches,
            warmup_steps=warmup_steps,
            tied_qk_init=tied_qk_init,
            threads=threads,
        )
        result = run_train(cfg, resume=resume)
    except _DOMAIN_ERRORS as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(1) from e
    last = result["history"][-1] if result["history"] else {}
    typer.echo(
        f"trained {result['episodes']} episodes, epoch {last.get('epoch', '-')}, "
        f"loss {last.get('loss', float('nan')):.4f}; checkpoint {result['checkpoint']}"
    )


@app.command(name="eval", short_help="Score a trained model like the paper's Table 1.")
def eval_(
    checkpoint: Path = typer.Argument(..., help="run folder (its last checkpoint) or an epoch folder"),
    out: Path = typer.Option(..., help="folder for predictions/<split>.parquet, metrics.json, metrics.md"),
    release: Path = typer.Option(None, help="release folder (default: the one trained on)"),
    replay: Path = typer.Option(None, help="replay tables (default: the ones trained on)"),
    features_dir: Path = typer.Option(None, help="precomputed features (default: the ones trained on)"),
    splits: str = typer.Option("valid_seen,valid_unseen,ood", help="comma-separated splits"),
    max_episodes: int = typer.Option(None, help="score a seeded sample of this many episodes per split"),
    qtypes: str = typer.Option(None, help="comma-separated qtypes (default: all)"),
    batch_size: int = typer.Option(64),
    holdout_set: int = typer.Option(None, help="report zero-shot long summaries for this set"),
    holdout_file: Path = typer.Option(None, help="holdout sets file (default: the one trained with)"),
    with_held_out: bool = typer.Option(False, help="score every held-out episode besides the sample"),
    threads: int = typer.Option(None, help="torch threads"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output (off a terminal: a line "
                               "per split)"),
) -> None:
    """Predict answers for valid_seen / valid_unseen / ood and score them like the paper's Table 1.

    \b
    Example:
      qagen eval runs/sym --out runs/sym/eval --splits valid_seen,valid_unseen,ood
    """
    need_extra("train")
    from qagen.plumbing import progress
    from qagen.train.evaluate import evaluate

    progress.set_quiet(quiet)

    try:
        report = evaluate(
            checkpoint,
            out,
            release=str(release) if release else None,
            replay=str(replay) if replay else None,
            features_dir=str(features_dir) if features_dir else None,
            splits=tuple(s for s in splits.split(",") if s),
            max_episodes=max_episodes,
            qtypes=tuple(q for q in qtypes.split(",") if q) if qtypes else None,
            batch_size=batch_size,
            holdout_set=holdout_set,
            holdout_file=str(holdout_file) if holdout_file else None,
            with_held_out=with_held_out,
            threads=threads,
        )
    except _DOMAIN_ERRORS as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(1) from e
    from qagen.train.evaluate import render_markdown

    typer.echo(render_markdown(report))
    typer.echo(f"wrote {out / 'metrics.md'}, {out / 'metrics.json'} and {out / 'predictions'}", err=True)
