"""The `cell` command line: run | check | tree | skills | runs | show | stats | perceive | train | sim | devices | tui.

User mistakes end in one line naming the file, key or device and what to do — never a traceback: every
`CellError` is caught by `CellGroup` and printed; exit code 1. ``--json`` outputs are documented in docs/cli.md.
Tests drive the commands through click's CliRunner on `cli`.
"""

from __future__ import annotations

import os

import click

from cell.errors import CellError, RecipeError

os.environ.setdefault("MUJOCO_GL", "egl")


class CellGroup(click.Group):
    """A click group that turns `CellError`s of any sub-command into one-line messages and exit code 1."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except RecipeError as e:
            for line in e.errors:
                click.echo(line, err=True)
            ctx.exit(1)
        except CellError as e:
            click.echo(f"error: {e}", err=True)
            ctx.exit(1)


@click.group(cls=CellGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="harnesscell")
def cli() -> None:
    """harnesscell: run wire-harness recipes on a real or simulated robot cell."""


main = cli  # console-script entry point (pyproject: cell = "cell.cli:main")


# Commands are added below, one section per area (core, sim, perception, devices, ui); sub-groups nest
# with @cli.group(cls=CellGroup).
