"""``replay`` command line: ``replay --splits ... --out DIR`` replays, ``replay report DIR`` reports."""

from __future__ import annotations

from pathlib import Path

import typer

from qagen.plumbing.cli import OneLineErrors, need_extra
from qagen.plumbing.errors import ALFRED_SPLITS, DataError, UsageError, check_parquet, parse_splits
from qagen.plumbing.executor import EXECUTORS

from .backends import NAMES

# Errors reach the user as one line, `replay: error: ...` (exit 2 usage, 1 data); see
# qagen.plumbing.cli.OneLineErrors.
app = typer.Typer(
    name="replay",
    cls=OneLineErrors,
    add_completion=False,
    pretty_exceptions_enable=False,
    invoke_without_command=True,
    rich_markup_mode=None,
)


def _fail(msg: str) -> None:
    raise UsageError(msg)


def _checked_source(splits: str, out: Path, source, alfred, backend: str, executor: str, workers,
                    paths: tuple) -> tuple:
    """The episode source and its chosen splits, once every option is known good (else one line:
    an unknown backend or executor, a missing file, an --out that is a file)."""
    from qagen.sources.registry import one_source, source_path

    spec = one_source(source, alfred)
    where = source_path(spec)
    if where is not None and not where.exists():
        raise DataError(f"{'--alfred' if alfred is not None else '--source'} {where}: no such file or folder")
    if spec is None or str(spec).startswith("alfred:"):
        chosen = parse_splits(splits, ALFRED_SPLITS)
    else:
        from qagen.sources.registry import open_source

        chosen = parse_splits(splits, open_source(spec).splits())
    if backend not in NAMES:
        _fail(f"unknown --backend {backend!r}; expected one of {', '.join(NAMES)}")
    if executor not in EXECUTORS:
        _fail(f"unknown --executor {executor!r}; expected one of {', '.join(EXECUTORS)}")
    if executor == "ray":
        need_extra("ray")
    if workers is not None and workers < 0:
        _fail(f"--workers must be 0 (all cores) or more, got {workers}")
    if out.exists() and not out.is_dir():
        _fail(f"--out {out}: is a file, not a folder")
    for flag, p in zip(("--cache", "--local-executable-path"), paths, strict=True):
        if p is not None and not p.exists():
            raise DataError(f"{flag} {p}: no such file or folder")
    return spec, chosen


def _echo_run(m: dict, out: Path) -> None:
    """One line per split of this run, then the summary of its quarantine reasons."""
    from qagen.sources.replay_tables import scenes_path

    from .quarantine import quarantined, summary

    for split, run in m["this_run"].items():  # the splits of this run, not every one in the folder
        c = m["splits"][split]
        typer.echo(
            f"{split}: {c['ok']} ok, {c['quarantined']} quarantined, {c['states']} states "
            f"({run['replayed']} replayed, {run['reused']} reused) — backend {m['backend'][split]}"
        )
        rest = f"every reason: column reason of {scenes_path(out, split)}"
        for line in summary(quarantined(out, split), rest_in=rest):
            typer.echo(f"  {line}")


@app.callback()
def replay(
    ctx: typer.Context,
    splits: str = typer.Option(
        None, help="comma-separated splits of the source, e.g. ALFRED's train,valid_seen,valid_unseen"
    ),
    out: Path = typer.Option(
        None, help="replay folder to write (episodes/, states/, scenes/, manifest.json)"
    ),
    alfred: Path = typer.Option(
        None, help="ALFRED json_2.1.0 archives folder or unpacked tree (else $ALFRED_DATA)"
    ),
    source: str = typer.Option(
        None, help="episode source instead of ALFRED: plain:PATH (plain-format .jsonl episodes, README), "
        "alfred:PATH, or a path"
    ),
    backend: str = typer.Option("auto", help="auto | thor | cache | geometry"),
    cache: Path = typer.Option(None, help="folder of thor dumps for the cache backend"),
    workers: int = typer.Option(
        None,
        help="worker processes (default: all cores; thor: one Unity player each, so min(4, cores/2): "
        "a player keeps about a core busy and its worker another, and one X display serves a few)",
    ),
    executor: str = typer.Option("local", help="local | ray"),
    force: bool = typer.Option(False, help="replay every episode again, ignoring earlier results"),
    x_display: str = typer.Option(None, help="X display for the thor backend, e.g. 0"),
    local_executable_path: Path = typer.Option(None, help="local AI2-THOR Unity build for the thor backend"),
    dump_dir: Path = typer.Option(
        None, help="thor backend: also dump per-state metadata here (for --backend cache)"
    ),
    timeout: float = typer.Option(
        None, help="thor backend: seconds one simulator action may take (default 10; a scene reset 6x) "
        "before the player is killed and restarted and the episode retried once, then quarantined"
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress output"),
) -> None:
    """Replay episodes (ALFRED's, or --source's): per-step agent pose and visible objects, and each
    scene's inventory.

    Writes DIR/states, DIR/scenes and DIR/manifest.json; `replay report DIR` checks their fidelity.
    Errors are one line; add --traceback (or QAGEN_TRACEBACK=1) for the traceback.

    \b
    Example:
      replay --splits valid_seen,valid_unseen --out build/replay \\
          --backend geometry
      replay --source plain:build/episodes.jsonl \\
          --splits valid_seen --out build/replay-plain
    """
    if ctx.invoked_subcommand is not None:
        return
    if not splits or out is None:
        _fail("give --splits and --out (see replay --help), or a command such as `replay report DIR`")
    spec, chosen = _checked_source(splits, out, source, alfred, backend, executor, workers,
                                   (cache, local_executable_path))
    from qagen.plumbing import progress

    progress.set_quiet(quiet)
    from .run import run_replay

    opts: dict = {
        k: str(v)
        for k, v in (
            ("x_display", x_display),
            ("local_executable_path", local_executable_path),
            ("dump_dir", dump_dir),
        )
        if v is not None
    }
    if timeout is not None:
        opts["timeout"] = timeout
    m = run_replay(chosen, out, source=spec, backend=backend, cache_dir=cache, workers=workers,
                   executor=executor, force=force, backend_opts=opts, progress=not quiet)
    _echo_run(m, out)
    typer.echo(f"wrote {out}/states, {out}/scenes, {out}/manifest.json")


@app.command(short_help="Fidelity of a replay against what ALFRED recorded.")
def report(
    replay_dir: Path = typer.Argument(..., help="a folder written by `replay --out`"),
    alfred: Path = typer.Option(None, help="ALFRED data, for the receptacle-pose check (else $ALFRED_DATA)"),
    source: str = typer.Option(
        None, help="episode source the replay was made from, for the scenes' layouts: plain:PATH, "
        "alfred:PATH or a path (default: ALFRED, where it knows the replayed scenes)"
    ),
) -> None:
    """Fidelity of a replay against what its source recorded (ALFRED's planner poses and boxes, a
    plain file's where it has them); writes report.md and report.json there.

    \b
    Example:
      replay report build/replay
      replay report build/replay-plain --source plain:build/episodes.jsonl
    """
    from qagen.sources.registry import one_source, source_path

    from .report import ReplayMissing, fidelity_report
    from .report_md import render_markdown

    spec = one_source(source, alfred)
    where = source_path(spec)
    if where is not None and not where.exists():
        raise DataError(f"{'--alfred' if alfred is not None else '--source'} {where}: no such file or folder")

    for folder in ("states", "scenes", "episodes"):  # a truncated table: named, before any work
        for p in sorted((replay_dir / folder).glob("*.parquet")):
            check_parquet(p)
    try:
        rep = fidelity_report(replay_dir, source=spec)
    except ReplayMissing as e:
        _fail(str(e))
    typer.echo(render_markdown(rep))


@app.command(short_help="Fit the geometry's object boxes to ALFRED's recorded boxes.")
def calibrate(
    alfred: Path = typer.Option(None, help="ALFRED data (else $ALFRED_DATA)"),
    out: Path = typer.Option(..., help="calibration JSON to write (shipped: replay/data/calibration.json)"),
    work: Path = typer.Option(Path("build/calibrate"), help="folder for the ingest and the cached evidence"),
    workers: int = typer.Option(None, help="worker processes (default: all cores)"),
) -> None:
    """Fit the geometry model's object boxes and slice positions to ALFRED's recorded target boxes.

    \b
    Example:
      replay calibrate --alfred ../shared/alfred \\
          --out replay/data/calibration.json
    """
    from .calibrate import calibrate as fit

    cal = fit(alfred, out, work=work, workers=workers)
    typer.echo(f"wrote {out}: {len(cal['types'])} types, {len(cal['slices'])} slice types")


@app.command(short_help="Fit the containers' interiors to the expert's pickups.")
def interiors(
    alfred: Path = typer.Option(None, help="ALFRED data (else $ALFRED_DATA)"),
    out: Path = typer.Option(..., help="interiors JSON to write (shipped: replay/data/interiors.json)"),
    work: Path = typer.Option(Path("build/interiors"), help="folder for the ingest"),
    workers: int = typer.Option(None, help="worker processes (default: all cores)"),
) -> None:
    """Fit each static container type's interior on train's first pickups from it opened, and
    print the containment table it gives on train and both valid splits (held out).

    \b
    Example:
      replay interiors --alfred ../shared/alfred --out replay/data/interiors.json
    """
    from qagen.sources.registry import one_source, open_source

    from .containment import (
        SPLITS,
        TRUSTED_CONTAINERS,
        TRUSTED_PRECISION,
        collect_evidence,
        containment_table,
        fit_and_write,
        trusted_types,
    )
    from .report_md import containment_markdown

    src = open_source(one_source(None, alfred))
    fit = fit_and_write(src, work, out, workers=workers)
    table = containment_table(collect_evidence(src, work, SPLITS, workers=workers))

    typer.echo(containment_markdown({"table": table, "trusted": sorted(TRUSTED_CONTAINERS)}))
    typer.echo(f"wrote {out}: {len(fit['types'])} interiors; types with precision ≥ {TRUSTED_PRECISION:g} "
               f"on every split: {', '.join(trusted_types(table)) or 'none'}")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
