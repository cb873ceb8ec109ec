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


# --- authoring ---
# `cell check`, `cell tree`, `cell skills`: validate recipes, draw their trees, list the skills a recipe can use.

@cli.command("check")
@click.argument("recipes", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=str))
@click.option("-p", "--param", "params", multiple=True, metavar="NAME=VALUE",
              help="override a recipe parameter (YAML value), validated like the file's own")
def check_cmd(recipes: tuple[str, ...], params: tuple[str, ...]) -> None:
    """Validate recipes without running them: 'ok: FILE' or every problem as FILE:LINE: key.path: what.

    Exits 1 when any recipe has a problem.
    """
    from cell.recipes import load_recipe, parse_param_overrides

    overrides = parse_param_overrides(params)
    failed = 0
    for path in recipes:
        try:
            load_recipe(path, overrides=overrides)
        except RecipeError as e:
            failed += 1
            for line in e.errors:
                click.echo(line)
        else:
            click.echo(f"ok: {path}")
    if failed:
        raise SystemExit(1)


@cli.command("tree")
@click.argument("recipe", type=click.Path(dir_okay=False, path_type=str))
@click.option("--format", "fmt", type=click.Choice(["ascii", "dot", "svg", "png"]), default="ascii",
              show_default=True, help="ascii: text with skill parameters; dot: Graphviz source; svg/png: drawn by Graphviz")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str),
              help="write to FILE (default: stdout; png defaults to RECIPE-NAME.png)")
@click.option("-p", "--param", "params", multiple=True, metavar="NAME=VALUE", help="override a recipe parameter")
def tree_cmd(recipe: str, fmt: str, output: str | None, params: tuple[str, ...]) -> None:
    """Draw the behaviour tree a recipe builds (validated first)."""
    import shutil
    from pathlib import Path

    from cell.recipes import load_recipe, parse_param_overrides
    from skills.builder import build_tree, render_dot, render_text

    r = load_recipe(recipe, overrides=parse_param_overrides(params))
    root = build_tree(r)
    data: bytes
    if fmt == "ascii":
        data = render_text(root).encode()
    elif fmt == "dot":
        data = render_dot(root).to_string().encode()
    else:
        if shutil.which("dot") is None:
            raise CellError(f"--format {fmt} needs Graphviz's `dot` on PATH: install it (apt install graphviz) "
                            f"or use --format ascii|dot")
        data = render_dot(root).create(prog="dot", format=fmt)
        if fmt == "png" and output is None:
            output = f"{Path(recipe).stem}.png"
    if output is None:
        click.echo(data.decode(), nl=False)
        return
    out = Path(output)
    try:
        out.write_bytes(data)
    except OSError as e:
        raise CellError(f"{output}: cannot write the drawing: {e.strerror}") from None
    click.echo(f"wrote {out}")


def _skill_rows() -> list[dict]:
    """Every registered skill as {name, summary, doc, causes, params: [{name, type, default, required, description}]}.

    ``summary`` is the docstring's first paragraph on one line (RST ``literal`` marks dropped).
    """
    from pydantic_core import PydanticUndefined, to_jsonable_python

    from skills.registry import all_skills

    rows = []
    for name, cls in all_skills().items():
        doc = (cls.__doc__ or "").strip()
        params = []
        for pname, f in cls.Params.model_fields.items():
            ann = f.annotation
            type_name = ann.__name__ if isinstance(ann, type) else str(ann).replace("typing.", "")
            if f.default is not PydanticUndefined:
                default = f.default
            elif f.default_factory is not None:
                default = f.default_factory()
            else:
                default = None
            params.append({"name": pname, "type": type_name, "required": f.is_required(),
                           "default": to_jsonable_python(default, fallback=str),
                           "description": f.description or ""})
        first_paragraph = doc.split("\n\n")[0]
        summary = " ".join(first_paragraph.split()).replace("``", "")
        rows.append({"name": name, "summary": summary, "doc": doc,
                     "causes": list(cls.causes), "params": params})
    return rows


@cli.command("skills")
@click.option("--json", "as_json", is_flag=True, help="print a JSON list instead of a table")
def skills_cmd(as_json: bool) -> None:
    """List every registered skill: what it does and its parameters with types and defaults."""
    import json

    rows = _skill_rows()
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title="skills", show_lines=True)
    table.add_column("skill", style="bold")
    table.add_column("what it does")
    table.add_column("parameters (type = default)")
    for row in rows:
        lines = []
        for p in row["params"]:
            text = escape(f"{p['name']}: {p['type']} (required)" if p["required"]
                          else f"{p['name']}: {p['type']} = {json.dumps(p['default'])}")
            if p["description"]:
                text += f" [dim]— {escape(p['description'])}[/dim]"
            lines.append(text)
        table.add_row(escape(row["name"]), escape(row["summary"]), "\n".join(lines) or "-")
    Console(soft_wrap=False).print(table)
