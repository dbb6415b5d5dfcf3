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
    release: Path = typer.Option(..., help="release folder whose questions to show (e.g. releases/v6, "
                                      "with the rows of its extended config; or releases/v6/extended)"),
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
        "(default: $ALFRED_DATA, else ../shared/alfred)",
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
      qagen show trial_T20190906_162502_940304 --release releases/v6 \\
          --replay build/replay
      qagen show --sample 50 --release releases/v6 --replay build/replay
    """
    from qagen.plumbing.errors import UsageError

    need_extra("stats")  # matplotlib draws the map
    from qagen.show.viewer import screenshot as take_screenshot
    from qagen.show.viewer import show_episode, show_sample

    if (episode is None) == (sample <= 0):
        raise UsageError("give either an EPISODE or --sample N")
    if episode is None:
        page = show_sample(release, replay, out, sample, seed, alfred=alfred, progress=progress)
    else:
        page = show_episode(episode, release, replay, out, split=split, alfred=alfred)
        if screenshot is not None:
            typer.echo(f"wrote {take_screenshot(page, screenshot, fragment=f'#step={step}')}")
    typer.echo(f"wrote {page}")
