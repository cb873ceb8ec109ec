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
        try:
            data = render_dot(root).create(prog="dot", format=fmt)
        except Exception as e:  # pydot reports Graphviz failures with assorted exception types
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise CellError(f"Graphviz `dot` could not draw the tree ({first}); try --format dot or ascii") from None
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


# --- runs ---
# `cell run`, `cell runs`, `cell show`, `cell stats`: run a recipe's trials and query the run log.
# JSON shapes are documented in docs/cli.md.

_DB_OPTION = click.option("--db", type=click.Path(dir_okay=False, path_type=str), default=None,
                          help="the run log (default: $CELL_HOME/cell.db)")


def _store(db: str | None):
    from cell.store import Store

    store = Store(db)
    if store.recovered:
        ids = ", ".join(str(i) for i in store.recovered)
        click.echo(f"note: marked run(s) {ids} aborted: their process ended without closing them", err=True)
    return store


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


@cli.command("run")
@click.argument("recipe", type=click.Path(dir_okay=False, path_type=str))
@click.option("-n", "--trials", type=click.IntRange(min=1), default=None,
              help="number of trials (default: the recipe's trials)")
@click.option("--seed", type=int, default=0, show_default=True, help="batch seed; trial i's world seed derives from it")
@click.option("--cell", "cell_ref", default=None, help="cell config path or name (default: the recipe's cell)")
@_DB_OPTION
@click.option("--json", "as_json", is_flag=True, help="print the summary as JSON on stdout")
@click.option("-p", "--param", "params", multiple=True, metavar="NAME=VALUE",
              help="override a recipe parameter (YAML value); repeat for several")
@click.option("--realtime", is_flag=True, help="on the simulated cell, also hold the tick rate in wall time")
@click.option("--max-duration", type=click.FloatRange(min=0, min_open=True), default=600.0, show_default=True,
              help="cell-clock seconds after which a trial fails with cause max_duration")
def run_cmd(recipe: str, trials: int | None, seed: int, cell_ref: str | None, db: str | None, as_json: bool,
            params: tuple[str, ...], realtime: bool, max_duration: float) -> None:
    """Run a recipe's trials on its cell (the simulated one by default) and log them.

    Progress goes to stderr; the per-trial table and the summary (successes with a 95 % Wilson interval,
    leading failure causes) or, with --json, the summary object go to stdout. Ctrl-C stops cleanly (the
    tree is interrupted and the robot stopped; exit 130); a batch ended by an e-stop or a device fault
    exits 1.
    """
    import json

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from cell.recipes import load_recipe, parse_param_overrides
    from cell.runner import Runner, TrialEnded, TrialStarted

    r = load_recipe(recipe, overrides=parse_param_overrides(params))
    store = _store(db)
    err = Console(stderr=True)
    n_trials = trials or r.trials
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=err, transient=False) as bar:
        task = bar.add_task(f"{r.name}", total=n_trials)

        def on_event(event) -> None:
            if isinstance(event, TrialStarted):
                bar.update(task, description=f"{r.name}: trial {event.trial + 1}/{event.trials} (run {event.run_id})")
            elif isinstance(event, TrialEnded):
                cause = f" ({event.failure_cause})" if event.failure_cause else ""
                bar.console.print(f"trial {event.trial + 1}/{n_trials}  run {event.run_id}: "
                                  f"{event.outcome}{cause}  {event.duration_s:.2f} s")
                bar.advance(task)

        runner = Runner(r, store=store, cell_ref=cell_ref, seed=seed, trials=trials, realtime=realtime,
                        on_event=on_event, max_duration_s=max_duration, tick_events=False)
        summary = runner.run()
    if as_json:
        click.echo(json.dumps(summary))
    else:
        _print_run_summary(store, summary)
    store.close()
    outcomes = {row["outcome"] for row in summary["runs"]}
    if "estopped" in outcomes or runner.lifecycle.state in ("faulted", "estopped"):
        raise SystemExit(1)
    if "stopped" in outcomes:
        raise SystemExit(130)


def _print_run_summary(store, summary: dict) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from cell.store.queries import leading_causes, wilson_interval

    table = Table(title=f"{summary['recipe']} (batch {summary['batch']})")
    for col in ("trial", "run", "outcome", "failure cause", "duration s"):
        table.add_column(col, justify="right" if col in ("trial", "run", "duration s") else "left")
    for i, row in enumerate(summary["runs"], start=1):
        style = {"success": "green", "failure": "red"}.get(row["outcome"], "yellow")
        table.add_row(str(i), str(row["id"]), f"[{style}]{row['outcome']}[/]", row["failure_cause"] or "",
                      f"{row['duration_s']:.2f}")
    out = Console(soft_wrap=True)
    out.print(table)
    k, n = summary["successes"], len(summary["runs"])
    lo, hi = wilson_interval(k, n)
    rate = f"{100 * k / n:.0f}%" if n else "-"
    ran = "" if n == summary["trials"] else f" (ended early: {summary['trials'] - n} trial(s) not run)"
    out.print(f"successes: {k}/{n} = {rate}  (95% Wilson interval {_pct(lo)}–{_pct(hi)}){ran}")
    causes = leading_causes(store, [row["id"] for row in summary["runs"]])
    if causes:
        out.print("leading failure causes: " + ", ".join(f"{c} ×{m}" for c, m in causes))


@cli.command("runs")
@click.option("--recipe", default=None, help="only runs of this recipe name")
@click.option("--limit", type=click.IntRange(min=1), default=20, show_default=True)
@_DB_OPTION
@click.option("--json", "as_json", is_flag=True, help="print a JSON list (newest first)")
def runs_cmd(recipe: str | None, limit: int, db: str | None, as_json: bool) -> None:
    """List the latest runs, newest first (outcome and cause after operator labels)."""
    import json

    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from cell.store.queries import list_runs

    store = _store(db)
    rows = list_runs(store, recipe=recipe, limit=limit)
    store.close()
    if as_json:
        click.echo(json.dumps(rows))
        return
    if not rows:
        click.echo("no runs yet: `cell run RECIPE` records some")
        return
    table = Table()
    for col in ("id", "recipe", "batch", "trial", "outcome", "failure cause", "duration s", "started (UTC)"):
        table.add_column(col)
    for r in rows:
        table.add_row(str(r["id"]), r["recipe"], r["batch"][:8], str(r["trial"]), r["outcome"],
                      r["failure_cause"] or "", "" if r["duration_s"] is None else f"{r['duration_s']:.2f}",
                      r["started"][5:19].replace("T", " "))
    Console(soft_wrap=True).print(table)


@cli.command("show")
@click.argument("run_id", type=int)
@_DB_OPTION
@click.option("--json", "as_json", is_flag=True, help="print the run, its attempts, artifacts and labels as JSON")
def show_cmd(run_id: int, db: str | None, as_json: bool) -> None:
    """One run in detail: provenance, attempts with causes and measurements, artifacts, number of events."""
    import json

    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from cell.store.queries import run_detail

    store = _store(db)
    d = run_detail(store, run_id)
    store.close()
    if as_json:
        click.echo(json.dumps(d))
        return
    run = d["run"]
    out = Console(soft_wrap=True)
    cause = f" ({run['failure_cause']})" if run["failure_cause"] else ""
    out.print(f"[bold]run {run['id']}[/]  {run['recipe']}  trial {run['trial']} of batch {run['batch']}: "
              f"[bold]{run['outcome']}[/]{cause}")
    if run["message"]:
        out.print(f"  {run['message'].splitlines()[0]}")
    dur = "-" if run["duration_s"] is None else f"{run['duration_s']:.2f} s cell time"
    out.print(f"  started {run['started']}  ended {run['ended'] or '-'}  {dur}  ticks {run['ticks'] or 0}")
    out.print(f"  recipe {run['recipe_path'] or '-'}  sha256 {(run['recipe_hash'] or '-')[:16]}  params {json.dumps(run['params'])}")
    out.print(f"  cell {run['cell']} ({run['cell_path'] or '-'}, sha256 {(run['cell_hash'] or '-')[:16]})  "
              f"seed {run['seed']}  trial seed {run['trial_seed']}")
    out.print(f"  code {run['code_version']}  host {run['host']}  pid {run['pid']}")
    if run["world"]:
        out.print(f"  world {json.dumps(run['world'])}")
    table = Table(title=f"attempts ({len(d['attempts'])})")
    for col in ("#", "skill", "node", "outcome", "cause", "s", "measurements", "artifacts"):
        table.add_column(col)
    for a in d["attempts"]:
        meas = ", ".join(f"{k}={_short(v)}" for k, v in a["measurements"].items())
        table.add_row(str(a["seq"]), a["skill"], a["node_path"], a["outcome"], a["cause"] or "",
                      "" if a["duration_s"] is None else f"{a['duration_s']:.2f}", meas,
                      "\n".join(x["path"] for x in a["artifacts"]))
    out.print(table)
    out.print(f"events: {d['events']}   artifacts: {len(d['artifacts'])}   labels: {len(d['labels'])}")
    for lab in d["labels"]:
        out.print(f"  label {lab['id']}: {lab['outcome'] or ''} {lab['cause'] or ''} {lab['note'] or ''}"
                  f" ({lab['author'] or '?'}, {lab['created']})")


def _short(v) -> str:
    import json

    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list) and v and all(isinstance(x, (int, float)) for x in v):
        return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
    text = json.dumps(v)
    return text if len(text) <= 40 else text[:37] + "..."


@cli.command("stats")
@click.option("--recipe", default=None, help="only this recipe name")
@click.option("--by", "by", default="recipe", show_default=True, metavar="recipe|skill|cause|param:NAME|day",
              help="what to group the success rates by")
@click.option("--since", default=None, metavar="DATE", help="only runs started on or after DATE (UTC, YYYY-MM-DD[THH:MM])")
@_DB_OPTION
@click.option("--json", "as_json", is_flag=True, help="print a JSON list of rows")
def stats_cmd(recipe: str | None, by: str, since: str | None, db: str | None, as_json: bool) -> None:
    """Success rates with 95 % Wilson intervals, by recipe, skill, failure cause, recipe parameter or day.

    Only runs (attempts) that ended in success or failure count; stopped, e-stopped and aborted runs do not.
    """
    import datetime as dt
    import json

    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from cell.store.queries import stats

    if since is not None:
        try:
            dt.datetime.fromisoformat(since)
        except ValueError:
            raise click.BadParameter(f"{since!r} is not a date; write YYYY-MM-DD or YYYY-MM-DDTHH:MM",
                                     param_hint="--since") from None
    store = _store(db)
    rows = stats(store, by=by, recipe=recipe, since=since)
    store.close()
    if as_json:
        click.echo(json.dumps(rows))
        return
    if not rows:
        click.echo("no finished runs match")
        return
    table = Table(title=f"success by {by}")
    cols = [c for c in rows[0] if c not in ("rate", "lo", "hi")]
    for c in cols:
        table.add_column(c)
    table.add_column("rate")
    table.add_column("95% interval")
    for row in rows:
        table.add_row(*[str(row[c]) for c in cols], _pct(row["rate"]), f"{_pct(row['lo'])}–{_pct(row['hi'])}")
    Console(soft_wrap=True).print(table)
