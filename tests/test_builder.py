"""The tree builder: decorator and composite semantics tick by tick (test-only skills, a fake cell clock),
interrupts reaching running skills, YAML and Python trees being one mechanism, `cell tree` and `cell skills`."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import py_trees
import pytest
from click.testing import CliRunner
from py_trees.common import Status
from pydantic import BaseModel, Field

from cell.cli import cli
from cell.errors import RecipeError
from cell.recipes import load_recipe
from skills.base import Skill, _NullSink, node_path
from skills.builder import (
    build_tree,
    inverter,
    parallel,
    render_dot,
    render_text,
    repeat,
    retry,
    selector,
    sequence,
    setup_tree,
    skill,
    skills_of,
    timeout,
)
from skills.registry import register

S, F, R, I = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.INVALID


@register("_test_succeed_after")
class _SucceedAfter(Skill):
    """RUNNING for ticks-1 ticks, then SUCCESS (test-only)."""

    class Params(BaseModel):
        ticks: int = Field(1, ge=1, description="ticks until done")

    def run(self):
        for _ in range(self.params.ticks - 1):
            yield


@register("_test_fail_after")
class _FailAfter(Skill):
    """RUNNING for ticks-1 ticks, then FAILURE with cause 'dropped' (test-only)."""

    class Params(BaseModel):
        ticks: int = 1

    causes = ("dropped",)

    def run(self):
        for _ in range(self.params.ticks - 1):
            yield
        self.fail("dropped", "let go")


@register("_test_fail_first")
class _FailFirst(Skill):
    """Fails its first `failures` executions, then succeeds (test-only)."""

    class Params(BaseModel):
        failures: int = 1

    causes = ("dropped",)

    def run(self):
        self.executions = getattr(self, "executions", 0) + 1
        if self.executions <= self.params.failures:
            self.fail("dropped")
        yield from ()  # succeeds on its first tick


@register("_test_forever")
class _Forever(Skill):
    """RUNNING until interrupted; counts halts (test-only)."""

    class Params(BaseModel):
        label: str = ""

    halts = 0

    def run(self):
        while True:
            yield

    def halt(self) -> None:
        self.halts += 1


class FakeClock:
    """Cell time that moves only when the test says so."""

    def __init__(self, dt: float = 0.25):
        self.t = 0.0
        self.dt = dt

    def now(self) -> float:
        return self.t

    def advance(self, dt: float | None = None) -> None:
        self.t += self.dt if dt is None else dt


@pytest.fixture
def cell():
    return SimpleNamespace(clock=FakeClock())


def ready(root, cell):
    """Set up every node with the cell and a recording sink; returns the sink."""
    sink = _NullSink()
    setup_tree(root, cell=cell, sink=sink)
    return sink


def run_ticks(root, cell, n, *nodes):
    """Tick ``n`` times (advancing the clock after each); the statuses of root and ``nodes`` per tick."""
    out = []
    for _ in range(n):
        root.tick_once()
        out.append(tuple(x.status for x in (root, *nodes)))
        cell.clock.advance()
    return out


# --- decorators -------------------------------------------------------------------------------

def test_retry_reruns_a_failing_child_up_to_attempts_in_total(cell):
    child = skill("_test_fail_first", failures=2)
    root = retry(child, attempts=3)
    sink = ready(root, cell)
    assert run_ticks(root, cell, 3, child) == [(R, F), (R, F), (S, S)]
    assert [r.outcome for r in sink.records] == ["failure", "failure", "success"]

    child2 = skill("_test_fail_first", failures=2)
    root2 = retry(child2, attempts=2)
    sink2 = ready(root2, cell)
    assert run_ticks(root2, cell, 2, child2) == [(R, F), (F, F)]
    assert [r.cause for r in sink2.records] == ["dropped", "dropped"]


def test_timeout_uses_the_cell_clock(cell):
    child = skill("_test_forever")
    root = timeout(child, seconds=1.0)
    sink = ready(root, cell)
    # no cell time passes: however many ticks (however much wall time), no timeout
    for _ in range(50):
        root.tick_once()
    assert (root.status, child.status) == (R, R)
    # 0.25 s of cell time per tick: the deadline (now + 1.0) is passed on the 5th advanced tick
    statuses = run_ticks(root, cell, 6, child)
    assert statuses == [(R, R)] * 5 + [(F, I)]
    assert child.halts == 1
    assert sink.records[-1].outcome == "interrupted"
    assert "timed out after 1 s" in root.feedback_message


def test_timeout_passes_through_a_child_that_finishes_in_time(cell):
    ok = skill("_test_succeed_after", ticks=3)
    root = timeout(ok, seconds=1.0)
    ready(root, cell)
    assert run_ticks(root, cell, 3, ok) == [(R, R), (R, R), (S, S)]
    bad = skill("_test_fail_after", ticks=2)
    root2 = timeout(bad, seconds=10)
    ready(root2, cell)
    assert run_ticks(root2, cell, 2, bad) == [(R, R), (F, F)]


def test_timeout_without_a_cell_refuses_to_tick():
    root = timeout(skill("_test_succeed_after"), seconds=1)
    with pytest.raises(RuntimeError, match="setup"):
        root.tick_once()


def test_repeat_runs_a_succeeding_child_count_times(cell):
    child = skill("_test_succeed_after", ticks=2)
    root = repeat(child, count=3)
    sink = ready(root, cell)
    assert run_ticks(root, cell, 6, child) == [(R, R), (R, S), (R, R), (R, S), (R, R), (S, S)]
    assert [r.outcome for r in sink.records] == ["success"] * 3

    failing = skill("_test_fail_after", ticks=1)
    root2 = repeat(failing, count=3)
    ready(root2, cell)
    assert run_ticks(root2, cell, 1, failing) == [(F, F)]


def test_inverter(cell):
    a, b, c = skill("_test_succeed_after"), skill("_test_fail_after"), skill("_test_succeed_after", ticks=2)
    for child, expected in [(a, [(F, S)]), (b, [(S, F)]), (c, [(R, R), (F, S)])]:
        root = inverter(child)
        ready(root, cell)
        assert run_ticks(root, cell, len(expected), child) == expected


# --- composites -------------------------------------------------------------------------------

def test_sequence_with_memory_does_not_rerun_finished_children(cell):
    a, b = skill("_test_succeed_after", ticks=1), skill("_test_succeed_after", ticks=3)
    root = sequence("seq", a, b)
    sink = ready(root, cell)
    assert run_ticks(root, cell, 3, a, b) == [(R, S, R), (R, S, R), (S, S, S)]
    assert [r.node_path for r in sink.records] == ["seq/_test_succeed_after", "seq/_test_succeed_after (2)"]


def test_selector_falls_back_to_the_next_child(cell):
    first, second = skill("_test_fail_after"), skill("_test_succeed_after", ticks=2)
    root = selector("fallback", first, second)
    sink = ready(root, cell)
    # on success the selector resets its other children (py_trees): the failed one goes back to INVALID
    assert run_ticks(root, cell, 2, first, second) == [(R, F, R), (S, I, S)]
    assert [r.skill for r in sink.records] == ["_test_fail_after", "_test_succeed_after"]  # first ran once

    both_fail = selector("all fail", skill("_test_fail_after"), skill("_test_fail_after"))
    ready(both_fail, cell)
    assert run_ticks(both_fail, cell, 1) == [(F,)]


def test_parallel_success_on_all_synchronises(cell):
    a, b = skill("_test_succeed_after", ticks=1), skill("_test_succeed_after", ticks=3)
    root = parallel("both", a, b, policy="success_on_all")
    sink = ready(root, cell)
    assert run_ticks(root, cell, 3, a, b) == [(R, S, R), (R, S, R), (S, S, S)]
    assert len(sink.records) == 2  # `a` was not re-run while waiting for `b`


def test_parallel_success_on_one_interrupts_the_others(cell):
    quick, slow = skill("_test_succeed_after", ticks=2), skill("_test_forever")
    root = parallel("race", quick, slow, policy="success_on_one")
    ready(root, cell)
    assert run_ticks(root, cell, 2, quick, slow) == [(R, R, R), (S, S, I)]
    assert slow.halts == 1


def test_parallel_success_on_selected(cell):
    watcher, worker = skill("_test_forever", name="watch"), skill("_test_succeed_after", ticks=2, name="work")
    root = parallel("watched", watcher, worker, policy="success_on_selected", selected=["work"])
    ready(root, cell)
    assert run_ticks(root, cell, 2, watcher, worker) == [(R, R, R), (S, I, S)]
    assert watcher.halts == 1


def test_parallel_failure_of_any_child_fails_it_and_halts_the_rest(cell):
    bad, other = skill("_test_fail_after", ticks=2), skill("_test_forever")
    root = parallel("p", bad, other, policy="success_on_all")
    ready(root, cell)
    assert run_ticks(root, cell, 2, bad, other) == [(R, R, R), (F, F, I)]
    assert other.halts == 1


def test_interrupting_the_root_reaches_the_running_skill(cell):
    leaf = skill("_test_forever")
    root = sequence("main", skill("_test_succeed_after"), retry(timeout(leaf, seconds=100), attempts=2))
    sink = ready(root, cell)
    run_ticks(root, cell, 3)
    assert leaf.status == R
    root.stop(Status.INVALID)  # what the runner does on Ctrl-C / stop
    assert leaf.status == I and leaf.halts == 1
    assert sink.records[-1].outcome == "interrupted" and sink.records[-1].node_path == "main/retry/timeout/_test_forever"


def test_behaviour_tree_setup_reaches_every_node(cell):
    leaf = skill("_test_forever")
    root = sequence("main", timeout(leaf, seconds=0.5))
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(cell=cell)
    assert leaf.cell is cell and root.children[0].clock is cell.clock
    for _ in range(4):
        tree.tick()
        cell.clock.advance()
    assert root.status == F and leaf.halts == 1


# --- YAML and Python: one mechanism --------------------------------------------------------------

RECIPE = """\
name: builder-demo
cell: cell.yaml
params: {n: 2}
tree:
  sequence:
    name: main
    children:
      - skill: _test_succeed_after
      - retry:
          attempts: $n
          child: {skill: _test_fail_first, with: {failures: 1}}
      - skill: _test_succeed_after
        with: {ticks: 2}
      - selector:
          children:
            - inverter: {child: {skill: _test_succeed_after}}
            - timeout: {seconds: 5, child: {skill: _test_succeed_after, with: {ticks: 3}}}
      - parallel:
          policy: success_on_selected
          selected: [1]
          children:
            - {skill: _test_forever, name: watch}
            - repeat: {count: 2, child: {skill: _test_succeed_after}}
"""


def python_tree():
    return sequence(
        "main",
        skill("_test_succeed_after"),
        retry(skill("_test_fail_first", failures=1), attempts=2),
        skill("_test_succeed_after", ticks=2),
        selector("selector",
                 inverter(skill("_test_succeed_after")),
                 timeout(skill("_test_succeed_after", ticks=3), seconds=5)),
        parallel("parallel", skill("_test_forever", name="watch"), repeat(skill("_test_succeed_after"), count=2),
                 policy="success_on_selected", selected=[1]),
    )


def write_recipe(tmp_path: Path) -> Path:
    (tmp_path / "cell.yaml").write_text("name: t\nrobot: {type: sim}\ngripper: {type: sim}\n")
    path = tmp_path / "demo.yaml"
    path.write_text(RECIPE)
    return path


def test_yaml_and_python_trees_build_and_tick_the_same(tmp_path, cell):
    yaml_root = build_tree(load_recipe(write_recipe(tmp_path)))
    py_root = python_tree()
    assert render_text(yaml_root) == render_text(py_root)

    traces = []
    for root in (yaml_root, py_root):
        clock_cell = SimpleNamespace(clock=FakeClock())
        sink = ready(root, clock_cell)
        nodes = list(root.iterate())
        trace = []
        for _ in range(12):
            root.tick_once()
            trace.append([(n.name, n.status) for n in nodes])
            clock_cell.clock.advance()
            if root.status != R:
                break
        traces.append((trace, [(r.node_path, r.outcome) for r in sink.records]))
    assert traces[0] == traces[1]
    assert yaml_root.status == S
    paths = [p for p, _ in traces[0][1]]
    assert "main/retry/_test_fail_first" in paths and "main/_test_succeed_after (2)" in paths
    assert ("main/parallel/watch", "interrupted") in traces[0][1]


def test_build_tree_makes_fresh_behaviours_and_unique_sibling_paths(tmp_path):
    recipe = load_recipe(write_recipe(tmp_path))
    a, b = build_tree(recipe), build_tree(recipe)
    assert {id(n) for n in a.iterate()}.isdisjoint({id(n) for n in b.iterate()})
    paths = [node_path(s) for s in skills_of(a)]
    assert len(paths) == len(set(paths))
    assert paths[0] == "main/_test_succeed_after" and paths[2] == "main/_test_succeed_after (2)"


def test_python_factories_validate_like_recipes():
    with pytest.raises(RecipeError, match="did you mean '_test_forever'"):
        skill("_test_forevr")
    with pytest.raises(RecipeError, match="with.tick: no such parameter"):
        skill("_test_succeed_after", tick=2)
    with pytest.raises(RecipeError, match="with.ticks"):
        skill("_test_succeed_after", ticks=0)
    with pytest.raises(ValueError, match="unknown policy"):
        parallel("p", skill("_test_forever"), policy="most")
    with pytest.raises(ValueError, match="needs at least one child"):
        sequence("empty")
    with pytest.raises(TypeError, match="node name"):
        sequence(skill("_test_forever"))
    with pytest.raises(ValueError, match="attempts"):
        retry(skill("_test_forever"), attempts=0)


# --- cell tree / cell skills -------------------------------------------------------------------

def test_cell_tree_ascii_shows_kinds_names_and_params(tmp_path):
    path = write_recipe(tmp_path)
    res = CliRunner().invoke(cli, ["tree", str(path)])
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    assert lines[0] == 'sequence "main"'
    assert "├── retry ×2" in lines
    assert "│   └── _test_fail_first failures=1" in lines
    assert '├── _test_succeed_after "_test_succeed_after (2)" ticks=2' in lines
    assert "│       └── _test_succeed_after ticks=3" in lines
    assert "└── parallel success_on_selected" in lines


def test_cell_tree_dot_svg_png(tmp_path):
    path = write_recipe(tmp_path)
    runner = CliRunner()
    dot = runner.invoke(cli, ["tree", str(path), "--format", "dot"])
    assert dot.exit_code == 0 and dot.output.startswith("digraph")
    assert dot.output.count("->") == len(list(build_tree(load_recipe(path)).iterate())) - 1
    svg_path, png_path = tmp_path / "t.svg", tmp_path / "t.png"
    assert runner.invoke(cli, ["tree", str(path), "--format", "svg", "-o", str(svg_path)]).exit_code == 0
    assert "<svg" in svg_path.read_text() and "retry ×2" in svg_path.read_text()
    assert runner.invoke(cli, ["tree", str(path), "--format", "png", "-o", str(png_path)]).exit_code == 0
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cell_tree_without_graphviz_is_one_clear_line(tmp_path, monkeypatch):
    path = write_recipe(tmp_path)
    monkeypatch.setattr(shutil, "which", lambda name: None)
    res = CliRunner().invoke(cli, ["tree", str(path), "--format", "svg"])
    assert res.exit_code == 1
    assert res.output.strip().count("\n") == 0 and "Graphviz" in res.output and "Traceback" not in res.output
    assert CliRunner().invoke(cli, ["tree", str(path), "--format", "dot"]).exit_code == 0  # dot text needs no binary


def test_cell_tree_of_a_bad_recipe_prints_its_errors(tmp_path):
    path = write_recipe(tmp_path)
    path.write_text(RECIPE.replace("attempts: $n", "attempts: $m"))
    res = CliRunner().invoke(cli, ["tree", str(path)])
    assert res.exit_code == 1
    assert res.output.strip() == (f"{path}:10: tree.sequence.children[1].retry.attempts: undefined parameter $m; "
                                  "defined here: n")


def test_render_dot_labels_every_node():
    graph = render_dot(python_tree())
    labels = [n.get("label") for n in graph.get_nodes() if n.get_name()[1:].isdigit()]
    assert len(labels) == len(list(python_tree().iterate()))
    assert any("timeout 5 s" in lab for lab in labels)


def test_cell_skills_table_and_json():
    runner = CliRunner()
    res = runner.invoke(cli, ["skills", "--json"])
    assert res.exit_code == 0
    rows = {r["name"]: r for r in json.loads(res.output)}
    row = rows["_test_succeed_after"]
    assert row["summary"] == "RUNNING for ticks-1 ticks, then SUCCESS (test-only)."
    assert row["params"] == [{"name": "ticks", "type": "int", "required": False, "default": 1,
                              "description": "ticks until done"}]
    assert rows["_test_fail_after"]["causes"] == ["dropped"]
    table = runner.invoke(cli, ["skills"])
    assert table.exit_code == 0
    assert "_test_succeed_after" in table.output and "ticks: int = 1" in table.output


# --- the built-in skills on the fake cell ------------------------------------------------------

REAL_RECIPE = """\
name: real-skills
cell: fake_cell.yaml
params: {settle: 0.5}
tree:
  sequence:
    name: main
    children:
      - skill: move_to
        with: {pose: above}
      - selector:
          name: settle
          children:
            - timeout: {seconds: 0.2, child: {skill: wait, with: {seconds: 1.0}}}
            - skill: wait
              with: {seconds: $settle}
      - skill: move_to
        with: {pose: home}
"""


def test_builtin_skills_under_a_cell_clock_timeout(tmp_path):
    from fake_cell import open_fake_cell, write_cell_config

    write_cell_config(tmp_path)
    (tmp_path / "real.yaml").write_text(REAL_RECIPE)
    root = build_tree(load_recipe(tmp_path / "real.yaml"))
    cell = open_fake_cell(tmp_path)
    sink = _NullSink()
    setup_tree(root, cell=cell, sink=sink)
    dt = 0.02
    for _ in range(2000):
        root.tick_once()
        if root.status != R:
            break
        cell.clock.advance(dt)
    assert root.status == S
    got = [(r.node_path, r.outcome) for r in sink.records]
    assert got == [("main/move_to", "success"), ("main/settle/timeout/wait", "interrupted"),
                   ("main/settle/wait", "success"), ("main/move_to (2)", "success")]
    interrupted = sink.records[1]
    assert 0.2 < interrupted.ended - interrupted.started <= 0.2 + 2 * dt  # cell seconds, not wall time
    assert sink.records[2].measurements["waited_s"] == pytest.approx(0.5, abs=2 * dt)


def test_builtin_skill_params_are_checked_at_load(tmp_path):
    from fake_cell import write_cell_config

    write_cell_config(tmp_path)
    bad = REAL_RECIPE.replace("{seconds: 1.0}", "{seconds: -1}").replace("{pose: home}", "{pose: home, sped: 1}")
    (tmp_path / "bad.yaml").write_text(bad)
    with pytest.raises(RecipeError) as info:
        load_recipe(tmp_path / "bad.yaml")
    assert [e.split(": ")[0] + ": " + e.split(": ")[1] for e in info.value.errors] == [
        f"{tmp_path / 'bad.yaml'}:13: tree.sequence.children[1].selector.children[0].timeout.child.with.seconds",
        f"{tmp_path / 'bad.yaml'}:17: tree.sequence.children[2].with.sped",
    ]
