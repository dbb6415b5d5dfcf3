"""The ``qagen`` Typer app; each command group lives in its own module and registers here.

Its command group, :class:`~qagen.plumbing.cli.OneLineErrors`, turns whatever goes wrong into
one line (``qagen.plumbing.cli``, shared with ``replay``).
"""

from __future__ import annotations

import typer

from qagen.plumbing.cli import OneLineErrors

app = typer.Typer(
    name="qagen",
    cls=OneLineErrors,
    help="Build, check and use question-answering corpora about a robot's past actions (ALFRED).\n\n"
         "Errors are one line (exit 2: usage, 1: data); add --traceback anywhere, or set "
         "QAGEN_TRACEBACK=1, for the full traceback.\n\n"
         "Example: qagen build --replay build/replay --out build/corpus",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain click help: wrapped to the terminal, never cut with "…"
)


__all__ = ["app"]
