"""``replay`` command line: ``replay --splits ... --out DIR`` replays, ``replay report DIR`` reports."""

from __future__ import annotations

from pathlib import Path

import typer

from qagen.alfred import AlfredNotFound

from .backends import NAMES
from .base import BackendUnavailable

app = typer.Typer(
    name="replay",
    add_completion=False,
    pretty_exceptions_enable=False,
    invoke_without_command=True,
)


def _fail(msg: str) -> None:
    typer.echo(f"replay: {msg}", err=True)
    raise typer.Exit(2)


@app.callback()
def replay(
    ctx: typer.Context,
    splits: str = typer.Option(
        None, help="comma-separated ALFRED splits, e.g. train,valid_seen,valid_unseen"
    ),
    out: Path = typer.Option(
        None, help="replay folder to write (episodes/, states/, scenes/, manifest.json)"
    ),
    alfred: Path = typer.Option(
        None, help="ALFRED json_2.1.0 archives folder or unpacked tree (else $ALFRED_DATA)"
    ),
    backend: str = typer.Option("auto", help="auto | thor | cache | geometry"),
    cache: Path = typer.Option(None, help="folder of thor dumps for the cache backend"),
    workers: int = typer.Option(None, help="worker processes (default: all cores)"),
    executor: str = typer.Option("local", help="local | ray"),
    force: bool = typer.Option(False, help="replay every episode again, ignoring earlier results"),
    x_display: str = typer.Option(None, help="X display for the thor backend, e.g. 0"),
    local_executable_path: Path = typer.Option(None, help="local AI2-THOR Unity build for the thor backend"),
    dump_dir: Path = typer.Option(
        None, help="thor backend: also dump per-state metadata here (for --backend cache)"
    ),
) -> None:
    """Replay ALFRED episodes: per-step agent pose and visible objects, and each scene's inventory.

    Writes DIR/states, DIR/scenes and DIR/manifest.json; `replay report DIR` checks their fidelity.

    Example: replay --splits valid_seen,valid_unseen --out build/replay --backend geometry
    """
    if ctx.invoked_subcommand is not None:
        return
    if not splits or out is None:
        _fail("give --splits and --out (see replay --help), or a command such as `replay report DIR`")
    if backend not in NAMES:
        _fail(f"unknown --backend {backend!r}; expected one of {', '.join(NAMES)}")
    from .run import run_replay

    opts = {
        k: str(v)
        for k, v in (
            ("x_display", x_display),
            ("local_executable_path", local_executable_path),
            ("dump_dir", dump_dir),
        )
        if v is not None
    }
    try:
        m = run_replay(
            [s.strip() for s in splits.split(",") if s.strip()],
            out,
            alfred=alfred,
            backend=backend,
            cache_dir=cache,
            workers=workers,
            executor=executor,
            force=force,
            backend_opts=opts,
        )
    except (BackendUnavailable, AlfredNotFound, ValueError) as e:
        _fail(str(e))
    for split, c in m["splits"].items():
        run = m["this_run"][split]
        typer.echo(
            f"{split}: {c['ok']} ok, {c['quarantined']} quarantined, {c['states']} states "
            f"({run['replayed']} replayed, {run['reused']} reused) — backend {m['backend'][split]}"
        )
    typer.echo(f"wrote {out}/states, {out}/scenes, {out}/manifest.json")


@app.command()
def report(
    replay_dir: Path = typer.Argument(..., help="a folder written by `replay --out`"),
    alfred: Path = typer.Option(None, help="ALFRED data, for the receptacle-pose check (else $ALFRED_DATA)"),
) -> None:
    """Fidelity of a replay against what ALFRED recorded; writes report.md and report.json there.

    Example: replay report build/replay
    """
    from .report import ReplayMissing, fidelity_report, render_markdown

    try:
        rep = fidelity_report(replay_dir, alfred=alfred)
    except (ReplayMissing, AlfredNotFound) as e:
        _fail(str(e))
    typer.echo(render_markdown(rep))


@app.command()
def calibrate(
    alfred: Path = typer.Option(None, help="ALFRED data (else $ALFRED_DATA)"),
    out: Path = typer.Option(..., help="calibration JSON to write (shipped: replay/data/calibration.json)"),
    work: Path = typer.Option(Path("build/calibrate"), help="folder for the ingest and the cached evidence"),
    workers: int = typer.Option(None, help="worker processes (default: all cores)"),
) -> None:
    """Fit the geometry model's object boxes and slice positions to ALFRED's recorded target boxes.

    Example: replay calibrate --alfred ../shared/alfred --out replay/data/calibration.json
    """
    from .calibrate import calibrate as fit

    try:
        cal = fit(alfred, out, work=work, workers=workers)
    except AlfredNotFound as e:
        _fail(str(e))
    typer.echo(f"wrote {out}: {len(cal['types'])} types, {len(cal['slices'])} slice types")


def main() -> None:
    app()
