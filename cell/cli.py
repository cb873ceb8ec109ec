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
    from cell.runtime import keep_arrays_on_heap

    keep_arrays_on_heap()  # image-sized arrays reused, not page-faulted in anew for every photo (cell/runtime.py)


main = cli  # console-script entry point (pyproject: cell = "cell.cli:main")


# Commands are added below, one section per area (core, sim, perception, devices, ui); sub-groups nest
# with @cli.group(cls=CellGroup).


# --- perception ---
# `cell perceive dlo` (cable instances from photos) and `cell train segmentation` (the cable segmenter).
# Groups are shared with other areas: reuse one if another section already made it.


def _subgroup(name: str, help_text: str) -> click.Group:
    existing = cli.commands.get(name)
    if isinstance(existing, click.Group):
        return existing
    group = CellGroup(name, help=help_text)
    cli.add_command(group)
    return group


_perceive_group = _subgroup("perceive", "Run perception on images: cables (DLOs).")
_train_group = _subgroup("train", "Train the models perception uses.")


@_train_group.command("segmentation")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="runs/segmentation", show_default=True,
              help="Folder for checkpoints (checkpoint_epochNN.pt, best.pt).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the data, the order and the init.")
@click.option("--epochs", type=int, default=10, show_default=True)
@click.option("--samples-per-epoch", type=int, default=1600, show_default=True)
@click.option("--batch-size", type=int, default=8, show_default=True)
@click.option("--renders", type=int, default=0, show_default=True,
              help="Simulator renders (with exact masks) to mix into training; 0 = procedural scenes only.")
@click.option("--time-budget", type=float, default=None, help="Stop after the epoch that passes this many seconds.")
@click.option("--lr", type=float, default=3e-3, show_default=True, help="Peak learning rate (one-cycle schedule).")
@click.option("--init", "init_weights", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Start from these weights (fine-tune) instead of a random initialisation.")
@click.option("--install", is_flag=True, help="Copy best.pt to the package weights (models/weights/cable_unet.pt).")
def train_segmentation(out_dir, seed, epochs, samples_per_epoch, batch_size, renders, time_budget, lr, init_weights,
                       install):
    """Train the cable segmenter from scratch (CPU), printing the validation IoU per epoch."""
    import shutil
    import sys

    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from models.train import TrainConfig, train_segmenter
    from models.weights import DEFAULT_WEIGHTS

    for name, value in (("--epochs", epochs), ("--samples-per-epoch", samples_per_epoch),
                        ("--batch-size", batch_size)):
        if value < 1:
            raise click.BadParameter(f"must be ≥ 1 (got {value})", param_hint=name)
    cfg = TrainConfig(seed=seed, epochs=epochs, samples_per_epoch=samples_per_epoch, batch_size=batch_size,
                      time_budget_s=time_budget, lr=lr, init_weights=init_weights)
    # torch's optimiser imports triton lazily; importing it after MuJoCo has opened an EGL context segfaults,
    # so load it first.
    import torch._dynamo  # noqa: F401

    train_frames, val_frames = _sim_training_frames(renders, seed) if renders > 0 else ([], [])
    command = "cell train segmentation " + " ".join(sys.argv[3:]) if len(sys.argv) > 3 else "cell train segmentation"
    with Progress(TextColumn("[bold]training"), BarColumn(), TextColumn("{task.completed}/{task.total} steps"),
                  TextColumn("loss {task.fields[loss]:.3f}"), TimeElapsedColumn(), TimeRemainingColumn()) as bar:
        task = bar.add_task("train", total=1, loss=float("nan"))

        def on_step(step, total, loss):
            bar.update(task, completed=step, total=total, loss=loss)

        def on_epoch(r):
            extra = f"  val IoU (renders) {r.val_iou_renders:.3f}" if r.val_iou_renders is not None else ""
            bar.console.print(f"epoch {r.epoch:2d}  loss {r.train_loss:.3f}  val IoU {r.val_iou:.3f}{extra}"
                              f"  ({r.seconds:.0f} s)")

        result = train_segmenter(cfg, out_dir, renders=train_frames, val_renders=val_frames, on_step=on_step,
                                 on_epoch=on_epoch, meta={"command": command})
    click.echo(f"best epoch {result.best_epoch}: val IoU {result.best_val_iou:.3f} → {result.weights_path}")
    if install:
        DEFAULT_WEIGHTS.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(result.weights_path, DEFAULT_WEIGHTS)
        click.echo(f"installed {DEFAULT_WEIGHTS}")


@_perceive_group.command("dlo")
@click.argument("images", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False))
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True,
              help="Folder for <stem>_mask.png, <stem>.json (and <stem>_overlay.png).")
@click.option("--json", "as_json", is_flag=True, help="Also print the results as a JSON list on stdout.")
@click.option("--overlay", is_flag=True, help="Also write <stem>_overlay.png: the splines drawn on the image.")
@click.option("--segmenter", type=click.Choice(["auto", "classical", "learned"]), default=None,
              help="Cable segmenter [default: auto — classical, the better on plain surfaces; where the "
                   "classical mask is partly not cable-shaped (textured or cluttered surfaces) both, and the "
                   "result with fewer loose cable ends is kept (docs/perception.md); learned when --weights "
                   "is given].")
@click.option("--weights", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Weights of the learned segmenter (default: the ones shipped with harnesscell).")
@click.option("--cable-width", "cable_width", type=click.FloatRange(min=0, min_open=True), default=None,
              metavar="PX", help="The cables' width in the photos' px, for cables wider than about 10 px in a "
                                 "640×480 view (thick cables, close-ups): each photo is read at the size where "
                                 "they are that wide, the results in its own px [default: photos as they are].")
def perceive_dlo_cmd(images, out_dir, as_json, overlay, segmenter, weights, cable_width):
    """Find the cables in photos: a mask, and per cable an ordered centreline, its radius and endpoints."""
    import json

    import cv2
    import numpy as np

    from perception.annotate import draw_instances
    from perception.dlo import perceive_dlo

    segmenter, seg = _segmenter_option(segmenter, weights)

    def one(path, rgb, out):
        res = perceive_dlo(rgb, segmenter=seg, method=segmenter, cable_width_px=cable_width)
        h, w = rgb.shape[:2]
        mask = res.mask if res.mask is not None and res.mask.shape == (h, w) else np.zeros((h, w), np.uint8)
        mask = np.where(mask > 0, 255, 0).astype(np.uint8)
        stem = path.stem
        cv2.imwrite(str(out / f"{stem}_mask.png"), mask)
        doc = {"image": str(path), "width": w, "height": h, "ok": res.ok, "reason": res.reason,
               "segmenter": res.segmenter or segmenter, "instances": [inst.to_json() for inst in res.instances],
               "mask": f"{stem}_mask.png",
               "elapsed_ms": {k: round(float(res.elapsed_ms.get(k, 0.0)), 2)
                              for k in ("segment", "instances", "total")}}
        if overlay:
            ov = draw_instances(rgb, res.instances, mask)
            cv2.imwrite(str(out / f"{stem}_overlay.png"), cv2.cvtColor(ov, cv2.COLOR_RGB2BGR))
            doc["overlay"] = f"{stem}_overlay.png"
        (out / f"{stem}.json").write_text(json.dumps(doc))
        what = f"{len(res.instances)} cable(s)" if res.ok else f"no result: {res.reason}"
        return doc, f"{path.name}: {what}  ({doc['segmenter']}, {doc['elapsed_ms']['total']:.0f} ms)"

    _each_photo(images, out_dir, as_json, one)


def _segmenter_option(segmenter, weights):
    """(method, loaded LearnedSegmenter or None) from the --segmenter and --weights options."""
    if segmenter is None:
        segmenter = "learned" if weights else "auto"
    elif weights and segmenter == "classical":
        raise CellError("--weights: only the learned segmenter has weights (drop --weights, or use --segmenter "
                        "learned or auto)")
    seg = None  # auto without --weights loads the shipped network only for a photo that needs it
    if segmenter == "learned" or (segmenter == "auto" and weights):
        from models.weights import load_segmenter
        from perception.segment import LearnedSegmenter

        try:
            seg = LearnedSegmenter(load_segmenter(weights)[0])
        except (FileNotFoundError, ValueError) as e:
            raise CellError(f"--weights: {e}") from None
    return segmenter, seg


def _each_photo(images, out_dir, as_json: bool, one) -> None:
    """`one(path, rgb, out folder) → (JSON doc, terminal line)` for each photo that can be read, in order; the
    line is printed unless `as_json`, where the docs are printed as one JSON list at the end. A photo that
    cannot be read is an error line, and the command exits 1 after the others."""
    import json
    from pathlib import Path

    import cv2

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results, unreadable = [], []
    for image in images:
        path = Path(image)
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            unreadable.append(str(path))
            click.echo(f"error: {path}: not a readable image (PNG/JPEG expected)", err=True)
            continue
        doc, line = one(path, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), out)
        results.append(doc)
        if not as_json:
            click.echo(line)
    if as_json:
        click.echo(json.dumps(results))
    if unreadable:
        raise CellError(f"{len(unreadable)} of {len(images)} image(s) could not be read: {', '.join(unreadable)}")


def _pixel_pair(value: str, name: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected two numbers as X,Y (got {value!r})", param_hint=name) from None
    return x, y


@_perceive_group.command("tip")
@click.argument("images", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False))
@click.option("--grasp", required=True, metavar="X,Y",
              help="The pixel where the wire leaves the fingers (fixed for a camera on the gripper).")
@click.option("--toward", default="1,0", show_default=True, metavar="DX,DY",
              help="The image direction the wire leaves the fingers in (the gripper's axis as the camera sees "
                   "it); the wire may leave up to 40° off it.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True,
              help="Folder for <stem>_tip.json (and <stem>_tip.png).")
@click.option("--json", "as_json", is_flag=True, help="Also print the results as a JSON list on stdout.")
@click.option("--overlay", is_flag=True, help="Also write <stem>_tip.png: the wire and its tip drawn on the image.")
@click.option("--segmenter", type=click.Choice(["auto", "classical", "learned"]), default=None,
              help="Cable segmenter, as for `cell perceive dlo` [default: auto; learned when --weights is given].")
@click.option("--weights", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Weights of the learned segmenter (default: the ones shipped with harnesscell).")
def perceive_tip_cmd(images, grasp, toward, out_dir, as_json, overlay, segmenter, weights):
    """The grasped wire's tip in gripper-camera photos: its point and outward direction in px (seed 001 §V).

    The wire is the cable that leaves --grasp along --toward, read off the photo from there where the
    segmenter lost it; its tip is fitted to the wire's own pixels at its end (docs/perception.md, Tip)."""
    import json
    import time

    import cv2
    import numpy as np

    from perception.annotate import draw_tip
    from perception.dlo import perceive_dlo
    from perception.tip import grasped_wire, select_tip

    g, t = _pixel_pair(grasp, "--grasp"), _pixel_pair(toward, "--toward")
    if np.hypot(*t) < 1e-9:
        raise click.BadParameter("is not a direction (0, 0)", param_hint="--toward")
    segmenter, seg = _segmenter_option(segmenter, weights)

    def one(path, rgb, out):
        h, w = rgb.shape[:2]
        if not (0 <= g[0] < w and 0 <= g[1] < h):
            raise CellError(f"--grasp {grasp}: outside {path} ({w}×{h} px)")
        res = perceive_dlo(rgb, segmenter=seg, method=segmenter)
        t0 = time.perf_counter()
        found = res.instances if res.ok else []
        wire = grasped_wire(found, rgb, np.array(g), t)
        tip = select_tip([wire], toward=t, mask=res.mask, rgb=rgb, grasp_px=g) if wire is not None else None
        tip_ms = (time.perf_counter() - t0) * 1e3
        ok = tip is not None and tip.ok
        doc = {"image": str(path), "width": w, "height": h, "ok": ok,
               "reason": None if ok else f"no wire leaves the grasp ({g[0]:g}, {g[1]:g}) along ({t[0]:g}, {t[1]:g}) "
                                         "within 40° in the segmentation or on the photo",
               "segmenter": res.segmenter or segmenter,
               "tip": [round(float(v), 2) for v in tip.point_px] if ok else None,
               "direction": [round(float(v), 4) for v in tip.direction_px] if ok else None,
               "wire": wire.to_json() if ok else None,
               "read_off_photo": ok and not any(wire is inst for inst in found),
               "elapsed_ms": {"segment": round(float(res.elapsed_ms.get("segment", 0.0)), 2),
                              "instances": round(float(res.elapsed_ms.get("instances", 0.0)), 2),
                              "tip": round(tip_ms, 2),
                              "total": round(float(res.elapsed_ms.get("total", 0.0)) + tip_ms, 2)}}
        if overlay:
            ov = draw_tip(rgb, wire if ok else None, tip.point_px if ok else None, tip.direction_px if ok else None,
                          grasp_px=np.array(g))
            cv2.imwrite(str(out / f"{path.stem}_tip.png"), cv2.cvtColor(ov, cv2.COLOR_RGB2BGR))
            doc["overlay"] = f"{path.stem}_tip.png"
        (out / f"{path.stem}_tip.json").write_text(json.dumps(doc))
        what = (f"tip ({doc['tip'][0]:.1f}, {doc['tip'][1]:.1f}) px, direction ({doc['direction'][0]:.3f}, "
                f"{doc['direction'][1]:.3f})" + (", the wire read off the photo" if doc["read_off_photo"] else "")
                if ok else f"no result: {doc['reason']}")
        return doc, f"{path.name}: {what}  ({doc['segmenter']}, {doc['elapsed_ms']['total']:.0f} ms)"

    _each_photo(images, out_dir, as_json, one)


def _sim_training_frames(n: int, seed: int, config_path: str = "recipes/cells/sim.yaml"):
    """`n` simulator renders (rgb, cable mask {0,1}) for training and max(1, n//5) for validation.

    Each render comes from a freshly randomised sim cell (seed-derived), from one of its cameras; the gripper
    camera is first moved to a random pose around `above_warehouse`. Lives on the cell side because
    perception/models must not import cell; plain arrays are what crosses over.
    """
    import numpy as np
    from rich.progress import Progress

    from cell.config import load_cell_config
    from cell.devices.sim import dataset_views, open_sim_cell

    cfg = load_cell_config(config_path)
    rng = np.random.default_rng([seed, 99])
    total = n + max(1, n // 5)
    frames = []
    with Progress(transient=True) as bar:
        task = bar.add_task("rendering sim frames", total=total)
        k = 0
        while len(frames) < total and k < 4 * total:
            cell = open_sim_cell(cfg, seed=seed * 100_003 + k)
            k += 1
            try:
                for name, frame in dataset_views(cell, rng):
                    masks = cell.truth.masks(name)
                    cable = np.zeros(frame.rgb.shape[:2], np.uint8)
                    for key, m in masks.items():
                        if key.startswith("cable"):
                            cable |= (m > 0).astype(np.uint8)
                    if cable.sum() >= 50:
                        frames.append((frame.rgb, cable))
                        bar.advance(task)
            finally:
                for close in cell.closers:
                    close()
    if len(frames) < 2:
        raise CellError(f"{config_path}: the simulated cell gave no frames with a visible cable; run with --renders 0")
    n_val = max(1, len(frames) // 6)
    return frames[:-n_val], frames[-n_val:]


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


def _read(db: str | None, query, *args, **kwargs):
    """Open the run log, run one read query on it (``query(store, *args, **kwargs)``) and close it, also when
    the query raises."""
    store = _store(db)
    try:
        return query(store, *args, **kwargs)
    finally:
        store.close()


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
    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from cell.recipes import load_recipe, parse_param_overrides
    from cell.runner import Runner, TrialEnded, TrialStarted

    r = load_recipe(recipe, overrides=parse_param_overrides(params))
    store = _store(db)
    err = Console(stderr=True)
    n_trials = trials or r.trials
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=err, transient=False) as bar:
        task = bar.add_task(escape(r.name), total=n_trials)

        def on_event(event) -> None:
            if isinstance(event, TrialStarted):
                bar.update(task, description=escape(f"{r.name}: trial {event.trial + 1}/{event.trials} "
                                                    f"(run {event.run_id})"))
            elif isinstance(event, TrialEnded):
                cause = escape(f" ({event.failure_cause})") if event.failure_cause else ""
                bar.console.print(f"trial {event.trial + 1}/{n_trials}  run {event.run_id}: "
                                  f"{event.outcome}{cause}  {event.duration_s:.2f} s cell time")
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

    table = Table(title=escape(f"{summary['recipe']} (batch {summary['batch']})"))
    for col in ("trial", "run", "outcome", "failure cause", "cell time s"):
        table.add_column(col, justify="right" if col in ("trial", "run", "cell time s") else "left")
    for i, row in enumerate(summary["runs"], start=1):
        style = {"success": "green", "failure": "red"}.get(row["outcome"], "yellow")
        table.add_row(str(i), str(row["id"]), f"[{style}]{row['outcome']}[/]", escape(row["failure_cause"] or ""),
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
        out.print(escape("leading failure causes: " + ", ".join(f"{c} ×{m}" for c, m in causes)))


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

    rows = _read(db, list_runs, recipe=recipe, limit=limit)
    if as_json:
        click.echo(json.dumps(rows))
        return
    if not rows:
        click.echo("no runs yet: `cell run RECIPE` records some")
        return
    table = Table()
    for col in ("id", "recipe", "batch", "trial", "outcome", "failure cause", "cell time s", "started (UTC)"):
        table.add_column(col)
    for r in rows:
        table.add_row(str(r["id"]), escape(r["recipe"]), r["batch"][:8], str(r["trial"] + 1), r["outcome"],
                      escape(r["failure_cause"] or ""), "" if r["duration_s"] is None else f"{r['duration_s']:.2f}",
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

    d = _read(db, run_detail, run_id)
    if as_json:
        click.echo(json.dumps(d))
        return
    run = d["run"]
    out = Console(soft_wrap=True)
    cause = escape(f" ({run['failure_cause']})") if run["failure_cause"] else ""
    out.print(f"[bold]run {run['id']}[/]  {escape(run['recipe'])}  trial {run['trial'] + 1} of batch {run['batch']}: "
              f"[bold]{run['outcome']}[/]{cause}")
    if run["message"]:
        out.print(escape(f"  {run['message'].splitlines()[0]}"))
    dur = "-" if run["duration_s"] is None else f"{run['duration_s']:.2f} s cell time"
    out.print(f"  started {run['started']}  ended {run['ended'] or '-'}  {dur}  ticks {run['ticks'] or 0}")
    out.print(escape(f"  recipe {run['recipe_path'] or '-'}  sha256 {(run['recipe_hash'] or '-')[:16]}  "
                     f"params {json.dumps(run['params'])}"))
    out.print(escape(f"  cell {run['cell']} ({run['cell_path'] or '-'}, sha256 {(run['cell_hash'] or '-')[:16]})  "
                     f"seed {run['seed']}  trial seed {run['trial_seed']}"))
    out.print(escape(f"  code {run['code_version']}  host {run['host']}  pid {run['pid']}"))
    if run["world"]:
        out.print(escape(f"  world {json.dumps(run['world'])}"))
    table = Table(title=f"attempts ({len(d['attempts'])})")
    for col in ("#", "skill", "node", "outcome", "cause", "s", "measurements", "artifacts"):
        table.add_column(col)
    for a in d["attempts"]:
        meas = ", ".join(f"{k}={_short(v)}" for k, v in a["measurements"].items())
        table.add_row(str(a["seq"]), escape(a["skill"]), escape(a["node_path"]), a["outcome"],
                      escape(a["cause"] or ""),
                      "" if a["duration_s"] is None else f"{a['duration_s']:.2f}", escape(meas),
                      escape("\n".join(x["path"] for x in a["artifacts"])))
    out.print(table)
    out.print(f"events: {d['events']}   artifacts: {len(d['artifacts'])}   labels: {len(d['labels'])}")
    for lab in d["labels"]:
        out.print(escape(f"  label {lab['id']}: {lab['outcome'] or ''} {lab['cause'] or ''} {lab['note'] or ''}"
                         f" ({lab['author'] or '?'}, {lab['created']})"))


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
    rows = _read(db, stats, by=by, recipe=recipe, since=since)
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
        table.add_row(*[escape(str(row[c])) for c in cols], _pct(row["rate"]), f"{_pct(row['lo'])}–{_pct(row['hi'])}")
    Console(soft_wrap=True).print(table)


# --- sim ---

@cli.group("sim", cls=CellGroup)
def sim_group() -> None:
    """The simulated cell and the fake UR controller."""


@sim_group.command("fake-ur")
@click.option("--host", default="127.0.0.42", show_default=True, help="loopback address to serve on (127.0.0.N)")
@click.option("--rate", type=float, default=250.0, show_default=True, help="RTDE stream rate cap, Hz")
@click.option("--contact-z", type=float, default=None, help="z (m) of a stiff surface the TCP can push on")
@click.option("--object-width", type=float, default=None, help="width (m) of an object between the fingers")
def sim_fake_ur(host: str, rate: float, contact_z: float | None, object_width: float | None) -> None:
    """Serve a fake UR5e controller + Robotiq gripper (RTDE 30004, script 30003, dashboard 29999, gripper 63352).

    It runs in a process of its own (ur_rtde's client holds the GIL while it connects); Ctrl-C stops it.
    Point a cell config's robot at the same address (recipes/cells/fake_ur.yaml uses 127.0.0.42).
    """
    import subprocess
    import sys

    if not host.startswith("127."):
        raise click.BadParameter("the fake serves loopback addresses only (127.0.0.N)", param_hint="--host")
    cmd = [sys.executable, "-m", "cell.sim.fake_ur", "--host", host, "--rate", str(rate)]
    if contact_z is not None:
        cmd += ["--contact-z", str(contact_z)]
    if object_width is not None:
        cmd += ["--object-width", str(object_width)]
    proc = subprocess.Popen(cmd)
    try:
        code = proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        code = proc.wait()
    if code not in (0, -2, -15):
        raise SystemExit(code)


# --- devices ---

@cli.group("devices", cls=CellGroup)
def devices_group() -> None:
    """Real devices: check that every device of a cell answers."""


@devices_group.command("check")
@click.option("--cell", "cell_ref", default="sim", show_default=True, help="cell config path or name")
@click.option("--deadline", type=click.FloatRange(min=0.5), default=15.0, show_default=True,
              help="seconds allowed per device (longer when the device's own timeouts are longer)")
def devices_check(cell_ref: str, deadline: float) -> None:
    """Connect to every device of a cell config and print one status line each (nothing moves).

    Exits 1 with the reason when a device fails or does not answer within its deadline.
    """
    from cell.config import load_cell_config
    from cell.devices.check import check_devices

    config = load_cell_config(cell_ref)

    def show(r) -> None:
        mark = click.style("ok  ", fg="green") if r.ok else click.style("FAIL", fg="red")
        click.echo(f"{mark} {r.key:<16} {r.line} ({r.seconds:.1f} s)")

    results = check_devices(config, deadline, on_result=show)
    failed = [r.key for r in results if not r.ok]
    if failed:
        raise CellError(f"{len(failed)} of {len(results)} devices of {config.path} failed: {', '.join(failed)}")


# --- sim (the simulated cell's views) ---
# Joins the `sim` group if another section made it already (the fake UR controller's), else makes it.

def _sim_group() -> click.Group:
    group = cli.commands.get("sim")
    if group is None:
        group = CellGroup("sim", help="The simulated cell: render a camera, list the scene's parts.")
        cli.add_command(group)
    return group


sim_views = _sim_group()


def _overrides(settings: tuple[str, ...]) -> dict:
    """``--set sim.cable_count=3`` … → a nested dict (values parsed as YAML)."""
    import yaml

    out: dict = {}
    for item in settings:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise click.BadParameter(f"{item!r}: write KEY=VALUE, e.g. sim.cable_count=3", param_hint="--set")
        node = out
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = yaml.safe_load(value)
    return out


def _open_sim(cell_ref: str, seed: int, pose: str | None = None, settings: tuple[str, ...] = ()):
    from cell.config import load_cell_config
    from cell.devices.sim import open_sim_cell
    from cell.errors import ConfigError

    config = load_cell_config(cell_ref)
    if not config.is_sim:
        raise ConfigError(f"{config.path}: robot.type is {config.robot.type!r}; `cell sim` needs a sim cell")
    cell = open_sim_cell(config, seed=seed, overrides=_overrides(settings))
    if pose is not None:
        cell.robot.move_l(cell.pose(pose), 0.5, 2.0)
        t0 = cell.clock.now()
        while not cell.robot.motion_done() and cell.clock.now() - t0 < 30:
            cell.clock.advance(1.0 / config.tick_hz)
        cell.clock.advance(0.2)
    return cell


@sim_views.command("view")
@click.option("--camera", required=True, help="camera name of the cell config (e.g. gripper, side, top)")
@click.option("-o", "--out", "out", required=True, type=click.Path(dir_okay=False), help="PNG file to write")
@click.option("--seed", type=int, default=0, show_default=True, help="seed of the randomised scene")
@click.option("--cell", "cell_ref", default="sim", show_default=True, help="cell config path or name")
@click.option("--pose", default=None, help="named pose to move the robot to first (e.g. correction)")
@click.option("--depth", "kind", flag_value="depth", help="write the depth image (colour-mapped, near = warm)")
@click.option("--seg", "kind", flag_value="seg", help="write the ground-truth instance masks")
@click.option("--set", "settings", multiple=True, metavar="KEY=VALUE",
              help="override a cell-config value, e.g. --set sim.cable_count=3 (repeatable)")
def sim_view(camera: str, out: str, seed: int, cell_ref: str, pose: str | None, kind: str | None,
             settings: tuple[str, ...]) -> None:
    """Render one camera of the simulated cell to a PNG."""
    from pathlib import Path

    import cv2

    from cell.devices.sim import view_image

    cell = _open_sim(cell_ref, seed, pose, settings)
    try:
        img = view_image(cell, camera, kind or "rgb")
    finally:
        cell.close()
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), img[..., ::-1]):
        raise click.ClickException(f"{out}: could not write the PNG (is the extension .png?)")
    click.echo(f"wrote {path} ({img.shape[1]}×{img.shape[0]}, {kind or 'rgb'}, camera {camera}, seed {seed})")


@sim_views.command("info")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--cell", "cell_ref", default="sim", show_default=True, help="cell config path or name")
@click.option("--sampled", is_flag=True, help="also list every randomised value of this seed")
@click.option("--set", "settings", multiple=True, metavar="KEY=VALUE",
              help="override a cell-config value, e.g. --set sim.cable_count=3 (repeatable)")
def sim_info(seed: int, cell_ref: str, sampled: bool, settings: tuple[str, ...]) -> None:
    """List the simulated cell's parts (and, with --sampled, the randomised values of the seed)."""
    from rich.console import Console
    from rich.table import Table

    from cell.devices.sim import describe

    cell = _open_sim(cell_ref, seed, settings=settings)
    try:
        table = Table(title=f"sim cell {cell.config.name!r}, seed {seed}")
        table.add_column("part")
        table.add_column("description")
        for part, text in describe(cell):
            table.add_row(part, text)
        console = Console(soft_wrap=True)
        console.print(table)
        if sampled:
            for key, value in cell.truth.sampled.items():
                console.print(f"{key}: {value}")
    finally:
        cell.close()



# --- ui ---
# `cell tui`: the operator terminal UI (cell/ui, docs/tui.md).

@cli.command("tui")
@click.option("--db", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="the run log (default: $CELL_HOME/cell.db)")
@click.option("--recipes", "recipes_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              help="folder of recipes to offer (default: ./recipes, else the recipes shipped with the source)")
@click.option("--realtime/--no-realtime", default=True, show_default=True,
              help="default of the 'real time' switch: pace a simulated cell to wall time for watching")
def tui_cmd(db: str | None, recipes_dir: str | None, realtime: bool) -> None:
    """The operator terminal UI: pick a recipe and run it, watch its tree, stop or e-stop it, read the
    history, label outcomes, see success rates. Keys are shown in the footer (1–4 switch screens, F9 e-stop)."""
    from cell.ui.app import create_app

    app = create_app(db=db, recipes_dir=recipes_dir, realtime=realtime)
    app.run()
