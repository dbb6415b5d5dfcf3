"""``qagen subset`` and ``qagen croissant``: the evaluation subset and the Croissant metadata of a release."""

from __future__ import annotations

from pathlib import Path

import typer

from qagen.plumbing.cli import need_extra

from .app import app


@app.command(short_help="Write subsets/scene_balanced.json: valid_seen questions the scene does not answer.")
def subset(
    release: Path = typer.Argument(..., help="release folder"),
    seed: int = typer.Option(0, help="seed of the draw that balances the answers"),
) -> None:
    """Write <release>/subsets/scene_balanced.json: per object yes/no and either/or type, valid_seen
    questions balanced (as many yes as no; either/or: first as second option) within each combination
    of the train-fitted baselines' answers (text-only, room, scene, memory), so each scores one half;
    with each baseline's accuracy on the subset.

    \b
    Example:
      qagen subset releases/v7 --seed 0
    """
    need_extra("audit")  # the baselines are the audit's
    from qagen.release.subset import write_subset

    path = write_subset(release, seed=seed)
    from qagen.plumbing.fileio import read_json

    s = read_json(path)
    for q, e in s["qtypes"].items():
        acc = e["accuracy"]
        typer.echo(f"{q}: {e['rows']:,} of {e['of']:,} rows; scene {acc['scene_majority']:.3f}, "
                   f"text best {e['text_best']:.3f} (<= {e['text_target']:.2f}), "
                   f"room best {e['room_best']:.3f}")
    typer.echo(f"wrote {path} ({s['rows']:,} questions)")


@app.command(short_help="Write croissant.json: the release's MLCommons Croissant metadata.")
def croissant(release: Path = typer.Argument(..., help="release folder")) -> None:
    """Write <release>/croissant.json (Croissant 1.0): the files with their sha256, one record set
    per config the card declares (questions, annotations, episodes, and each config folder's) with
    its columns, and the subset file where there is one. datePublished: SOURCE_DATE_EPOCH where set,
    else the date an earlier croissant.json of the folder gives, else today.

    \b
    Example:
      qagen croissant releases/v7
    """
    from qagen.release.croissant import write_croissant

    typer.echo(f"wrote {write_croissant(release)}")
