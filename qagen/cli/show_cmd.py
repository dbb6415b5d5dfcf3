"""``qagen show``: pages that show an episode — map, path, view cone, visible objects, questions."""

from __future__ import annotations

from pathlib import Path

import typer

from qagen.plumbing.cli import need_extra

from .app import app


@app.command(short_help="A page of one episode: map, path, what it saw, its questions.")
def show(
    episode: str = typer.Argument(
        None, help="episode id (ALFRED task_id), task path or trial folder; leave out with --sample"
    ),
    release: Path = typer.Option(..., help="release folder whose questions to show (e.g. releases/v7, "
                                      "with the rows of its extended config; or releases/v7/extended)"),
    replay: Path = typer.Option(
        ..., help="replay folder the release was built from (episodes/, states/, scenes/)"
    ),
    out: Path = typer.Option(
        Path("build/show"), help="folder to write <episode_id>/index.html (+ index.html)"
    ),
    split: str = typer.Option(None, help="split of EPISODE, when it is in more than one"),
    sample: int = typer.Option(0, help="instead of one episode: N episodes across splits and room types"),
    seed: int = typer.Option(0, help="seed of the --sample draw"),
    alfred: Path = typer.Option(
        None,
        help="ALFRED archives or tree, for the floor grid and recorded masks "
        "(default: $ALFRED_DATA, else ../shared/alfred, where it knows the episode's scene)",
    ),
    source: str = typer.Option(
        None, help="episode source the replay was made from instead of ALFRED, for the scene's layout "
        "and recorded masks: plain:PATH, alfred:PATH or a path"
    ),
    screenshot: Path = typer.Option(
        None, help="also save a PNG of EPISODE's page as headless Chromium shows it (1400x1000)"
    ),
    step: int = typer.Option(0, help="the slider's step in the --screenshot"),
    progress: bool = typer.Option(True, help="progress bar (--sample)"),
) -> None:
    """Write a self-contained page of one episode (or, with --sample, N pages and an index).

    Open <out>/<episode_id>/index.html from disk: no server needed.

    \b
    Example:
      qagen show trial_T20190906_162502_940304 --release releases/v7 \\
          --replay build/replay
      qagen show --sample 50 --release releases/v7 --replay build/replay
      qagen show mykitchen1_mug_sink --release build/corpus-plain \\
          --replay build/replay-plain --source plain:build/episodes.jsonl
    """
    from qagen.plumbing.errors import DataError, UsageError

    need_extra("stats")  # matplotlib draws the map
    from qagen.show.viewer import screenshot as take_screenshot
    from qagen.show.viewer import show_episode, show_sample
    from qagen.sources.registry import one_source, source_path

    if (episode is None) == (sample <= 0):
        raise UsageError("give either an EPISODE or --sample N")
    spec = one_source(source, alfred)
    where = source_path(spec)
    if where is not None and not where.exists():
        raise DataError(f"{'--alfred' if alfred is not None else '--source'} {where}: no such file or folder")
    if episode is None:
        page = show_sample(release, replay, out, sample, seed, source=spec, progress=progress)
    else:
        page = show_episode(episode, release, replay, out, split=split, source=spec)
        if screenshot is not None:
            typer.echo(f"wrote {take_screenshot(page, screenshot, fragment=f'#step={step}')}")
    typer.echo(f"wrote {page}")
