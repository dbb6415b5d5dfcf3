"""``qagen train`` and ``qagen eval``: the bridge + T5 trainer (needs the ``train`` extra).

torch and transformers are imported inside the commands, so ``qagen --help`` and every other
command work without them.
"""

from __future__ import annotations

import contextlib
import inspect
from pathlib import Path

import typer

from qagen.plumbing.cli import need_extra
from qagen.plumbing.errors import DataError, QagenError

from .app import app


@contextlib.contextmanager
def domain_errors():
    """The trainer's ValueError / LookupError / RuntimeError say what is wrong with the data (no
    replay tables, no rows, a missing checkpoint): the one-line handler shows them as such."""
    try:
        yield
    except (ValueError, LookupError, RuntimeError) as e:
        if isinstance(e, QagenError):
            raise
        raise DataError(str(e)) from e


def _train(resume: bool = False, quiet: bool = False, **options) -> None:
    need_extra("train")
    from qagen.plumbing import progress
    from qagen.train.options import from_options
    from qagen.train.trainer import train as run_train

    progress.set_quiet(quiet)
    cfg = from_options(options)
    with domain_errors():
        result = run_train(cfg, resume=resume)
    last = result["history"][-1] if result["history"] else {}
    typer.echo(
        f"trained {result['episodes']} episodes, epoch {last.get('epoch', '-')}, "
        f"loss {last.get('loss', float('nan')):.4f}; checkpoint {result['checkpoint']}"
    )


def _train_signature() -> inspect.Signature:
    """TrainConfig's fields as options (``qagen.train.options``), then --resume and --quiet."""
    from qagen.train.options import typer_parameters

    kw = inspect.Parameter.KEYWORD_ONLY
    return inspect.Signature([
        *typer_parameters(),
        inspect.Parameter(
            "resume", kw, default=typer.Option(False, help="continue from <out>/checkpoints/last.json"),
            annotation=bool,
        ),
        inspect.Parameter(
            "quiet", kw, annotation=bool, default=typer.Option(
                False, "--quiet", "-q", help="no progress output (off a terminal: a line per epoch)"
            ),
        ),
    ])


_train.__signature__ = _train_signature()  # type: ignore[attr-defined]
_train.__doc__ = """Train the bridge network + T5 on a release's train split; one checkpoint per epoch.

    The defaults are the protocol that learns (docs/train-results.md): symbolic words, the
    encoder's queries starting as its keys, shuffled length-grouped batches.

    \b
    Example:
      qagen train --release releases/v7 --replay build/replay --out runs/sym
      qagen train --release releases/v7 --replay build/replay --out runs/ext \\
          --extended releases/v7/extended --frame-instances --frame-plan-steps
    """
app.command(name="train", short_help="Train the bridge network + T5 on a release (train extra).")(_train)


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

    with domain_errors():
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
    from qagen.train.evaluate import render_markdown

    typer.echo(render_markdown(report))
    typer.echo(f"wrote {out / 'metrics.md'}, {out / 'metrics.json'} and {out / 'predictions'}", err=True)
