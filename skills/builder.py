"""Tree specs → py_trees trees, and the same trees written in Python.

One mechanism for both: the factory functions below (`sequence`, `selector`, `parallel`, `retry`, `timeout`,
`repeat`, `inverter`, `skill`) build py_trees behaviours, and `build_tree` walks a validated spec (from
`cell.recipes.load_recipe`) calling exactly these factories::

    from skills.builder import sequence, retry, timeout, skill

    root = sequence("insert wire",
                    skill("move_to", pose="home"),
                    retry(skill("grasp", distance_from_tip=0.03), attempts=2),
                    timeout(skill("insert", hole="terminal_1"), seconds=30))

Semantics (the run is lockstep with a simulated clock, so time is *cell* time):

- ``sequence`` / ``selector``: py_trees composites, ``memory=True`` by default (a running child is resumed,
  finished children are not re-ticked — what a robot task wants).
- ``parallel``: every child ticked each tick; policy ``success_on_all`` | ``success_on_one`` |
  ``success_on_selected`` (no default: the choice matters). Any child's FAILURE fails the parallel and
  interrupts the others.
- ``retry(child, attempts)``: runs a failing child again, up to ``attempts`` runs in total.
- ``timeout(child, seconds)``: FAILURE, interrupting the child, once ``seconds`` of cell time
  (``cell.clock.now()``) have passed — not wall time, unlike py_trees' Timeout.
- ``repeat(child, count)``: runs a succeeding child ``count`` times; its first FAILURE is the result.
- ``inverter(child)``: SUCCESS ⇄ FAILURE.

Node names: a composite's ``name`` or its kind; a skill leaf's ``name`` or its skill name. Siblings with
the same name get " (2)", " (3)" … appended, so node paths ('insert wire/retry/grasp') are unique and
readable in the run log. Call `setup_tree(root, cell=…, sink=…)` (or py_trees' ``BehaviourTree.setup``)
so that every node — skills and timeouts alike — receives the cell.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Union

import py_trees
from py_trees.common import ParallelPolicy, Status
from pydantic import BaseModel, ValidationError

from cell.errors import RecipeError, validation_lines
from skills import registry
from skills.base import Skill

COMPOSITE_KINDS = ("sequence", "selector", "parallel")
DECORATOR_KINDS = ("retry", "timeout", "repeat", "inverter")
PARALLEL_POLICIES = ("success_on_all", "success_on_one", "success_on_selected")


# --------------------------------------------------------------------------------------------------
# Specs (what cell.recipes produces; plain data, no behaviours yet)
# --------------------------------------------------------------------------------------------------
@dataclass
class SkillSpec:
    """A skill leaf: the registered skill name, its validated Params instance and the node name."""

    skill: str
    params: BaseModel
    name: str
    source: str = ""  # "FILE:LINE" where it was written


@dataclass
class CompositeSpec:
    """sequence | selector | parallel. ``selected``: indices of children (success_on_selected)."""

    kind: str
    name: str
    children: list["NodeSpec"]
    memory: bool = True
    policy: str | None = None
    selected: list[int] = field(default_factory=list)
    synchronise: bool = True
    source: str = ""


@dataclass
class DecoratorSpec:
    """retry (attempts) | timeout (seconds) | repeat (count) | inverter, around exactly one child."""

    kind: str
    name: str
    child: "NodeSpec"
    attempts: int | None = None
    seconds: float | None = None
    count: int | None = None
    source: str = ""


NodeSpec = Union[SkillSpec, CompositeSpec, DecoratorSpec]


# --------------------------------------------------------------------------------------------------
# Decorators
# --------------------------------------------------------------------------------------------------
class Retry(py_trees.decorators.Retry):
    """Run a failing child again, up to ``attempts`` runs in total; SUCCESS as soon as one succeeds."""

    kind = "retry"

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, attempts: int):
        if attempts < 1:
            raise ValueError(f"retry {name!r}: attempts must be ≥ 1, got {attempts}")
        super().__init__(name=name, child=child, num_failures=attempts)
        self.attempts = attempts


class Repeat(py_trees.decorators.Repeat):
    """Run a succeeding child ``count`` times in a row; the first FAILURE ends it with FAILURE."""

    kind = "repeat"

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, count: int):
        if count < 1:
            raise ValueError(f"repeat {name!r}: count must be ≥ 1, got {count}")
        super().__init__(name=name, child=child, num_success=count)
        self.count = count


class Inverter(py_trees.decorators.Inverter):
    """SUCCESS ⇄ FAILURE of the child; RUNNING stays RUNNING."""

    kind = "inverter"


class Timeout(py_trees.decorators.Decorator):
    """FAILURE, interrupting the child, when it is still RUNNING after ``seconds`` of *cell* time.

    The clock is the cell's (``setup(cell=…)`` → ``cell.clock``; or ``setup(clock=…)``), because the
    simulated cell runs in lockstep faster than real time: a wall-clock timeout would fire at the wrong
    moment. The deadline is set when the decorator starts (``initialise``); the child is ticked first, so
    a child that finishes on the deadline tick keeps its result.
    """

    kind = "timeout"

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, seconds: float):
        if not seconds > 0:
            raise ValueError(f"timeout {name!r}: seconds must be > 0, got {seconds}")
        super().__init__(name=name, child=child)
        self.seconds = float(seconds)
        self.clock = None
        self.deadline = float("inf")

    def setup(self, **kwargs: Any) -> None:
        clock = kwargs.get("clock")
        cell = kwargs.get("cell")
        if clock is None and cell is not None:
            clock = cell.clock
        if clock is not None:
            self.clock = clock

    def initialise(self) -> None:
        if self.clock is None:
            raise RuntimeError(f"timeout {self.name!r} ticked before setup(cell=...) gave it the cell clock")
        self.deadline = self.clock.now() + self.seconds
        self.feedback_message = ""

    def update(self) -> Status:
        if self.decorated.status == Status.RUNNING and self.clock.now() > self.deadline:
            self.feedback_message = f"timed out after {self.seconds:g} s of cell time"
            self.decorated.stop(Status.INVALID)  # interrupt: running skills halt()
            return Status.FAILURE
        return self.decorated.status


# --------------------------------------------------------------------------------------------------
# Factories (Python trees; build_tree uses them too)
# --------------------------------------------------------------------------------------------------
def _check_children(kind: str, name: Any, children: tuple) -> list[py_trees.behaviour.Behaviour]:
    if not isinstance(name, str):
        raise TypeError(f"{kind}(name, *children): the first argument is the node name, got {type(name).__name__}")
    if not children:
        raise ValueError(f"{kind} {name!r} needs at least one child")
    for c in children:
        if not isinstance(c, py_trees.behaviour.Behaviour):
            raise TypeError(f"{kind} {name!r}: children are behaviours, got {type(c).__name__}")
    unique_sibling_names(children)
    return list(children)


def unique_sibling_names(children: tuple | list) -> None:
    """Rename duplicates among siblings: the second 'move_to' becomes 'move_to (2)' (node paths stay unique)."""
    seen: dict[str, int] = {}
    taken = {c.name for c in children}
    for c in children:
        if c.name not in seen:
            seen[c.name] = 1
            continue
        n = seen[c.name]
        base = c.name
        while True:
            n += 1
            candidate = f"{base} ({n})"
            if candidate not in taken:
                break
        seen[base] = n
        taken.add(candidate)
        c.name = candidate


def sequence(name: str, *children: py_trees.behaviour.Behaviour, memory: bool = True) -> py_trees.composites.Sequence:
    """Children in order; FAILURE at the first failing child, SUCCESS when all succeeded."""
    node = py_trees.composites.Sequence(name=name, memory=memory, children=_check_children("sequence", name, children))
    node.kind = "sequence"
    return node


def selector(name: str, *children: py_trees.behaviour.Behaviour, memory: bool = True) -> py_trees.composites.Selector:
    """Children in order until one succeeds (fallback); FAILURE when all failed."""
    node = py_trees.composites.Selector(name=name, memory=memory, children=_check_children("selector", name, children))
    node.kind = "selector"
    return node


def parallel(name: str, *children: py_trees.behaviour.Behaviour, policy: str,
             selected: list[int | str] | tuple = (), synchronise: bool = True) -> py_trees.composites.Parallel:
    """All children every tick. ``policy``: success_on_all | success_on_one | success_on_selected.

    ``selected`` (success_on_selected only): the children, by index or name, whose success is the parallel's
    success. ``synchronise``: a child that succeeded is not ticked again until the parallel ends.
    """
    kids = _check_children("parallel", name, children)
    if policy == "success_on_all":
        if selected:
            raise ValueError(f"parallel {name!r}: selected is only for policy success_on_selected")
        pol: ParallelPolicy.Base = ParallelPolicy.SuccessOnAll(synchronise=synchronise)
    elif policy == "success_on_one":
        if selected:
            raise ValueError(f"parallel {name!r}: selected is only for policy success_on_selected")
        pol = ParallelPolicy.SuccessOnOne()
    elif policy == "success_on_selected":
        if not selected:
            raise ValueError(f"parallel {name!r}: success_on_selected needs selected children")
        chosen = []
        for s in selected:
            if isinstance(s, int):
                chosen.append(kids[s])
            else:
                matches = [k for k in kids if k.name == s]
                if len(matches) != 1:
                    raise ValueError(f"parallel {name!r}: selected {s!r} names {len(matches)} children")
                chosen.append(matches[0])
        pol = ParallelPolicy.SuccessOnSelected(children=chosen, synchronise=synchronise)
    else:
        raise ValueError(f"parallel {name!r}: unknown policy {policy!r}; one of {', '.join(PARALLEL_POLICIES)}")
    node = py_trees.composites.Parallel(name=name, policy=pol, children=kids)
    node.kind = "parallel"
    node.policy_name = policy
    return node


def retry(child: py_trees.behaviour.Behaviour, attempts: int, name: str = "retry") -> Retry:
    """Run a failing ``child`` again, ``attempts`` runs in total."""
    return Retry(name, child, attempts)


def timeout(child: py_trees.behaviour.Behaviour, seconds: float, name: str = "timeout") -> Timeout:
    """Interrupt ``child`` and fail after ``seconds`` of cell time."""
    return Timeout(name, child, seconds)


def repeat(child: py_trees.behaviour.Behaviour, count: int, name: str = "repeat") -> Repeat:
    """Run a succeeding ``child`` ``count`` times."""
    return Repeat(name, child, count)


def inverter(child: py_trees.behaviour.Behaviour, name: str = "inverter") -> Inverter:
    """SUCCESS ⇄ FAILURE of ``child``."""
    return Inverter(name=name, child=child)


def skill(skill_name: str, params: BaseModel | dict | None = None, /, *, name: str | None = None,
          **kwargs: Any) -> Skill:
    """A skill leaf: ``skill("move_to", pose="home")``; params as keywords, a dict or a Params instance.

    Keywords are merged into ``params`` (pass a dict for a parameter that is called ``name``). The values
    are validated against the skill's Params model; a mistake raises RecipeError.
    """
    known = registry.all_skills()
    if skill_name not in known:
        import difflib

        close = difflib.get_close_matches(skill_name, known, n=3)
        hint = f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""
        raise RecipeError([f"skill {skill_name!r}: unknown skill{hint}; `cell skills` lists them"])
    cls = known[skill_name]
    if isinstance(params, BaseModel):
        if kwargs:
            params = params.model_copy(update=kwargs)
        instance = params
    else:
        values = {**(params or {}), **kwargs}
        extra = [k for k in values if k not in cls.Params.model_fields]
        if extra:
            raise RecipeError([f"skill {skill_name!r}: with.{k}: no such parameter; its parameters: "
                               f"{', '.join(cls.Params.model_fields) or 'none'}" for k in extra])
        try:
            instance = cls.Params.model_validate(values)
        except ValidationError as e:
            raise RecipeError(validation_lines(e, f"skill {skill_name!r}", "with")) from None
    return cls(params=instance, name=name or skill_name)


# --------------------------------------------------------------------------------------------------
# Spec → tree
# --------------------------------------------------------------------------------------------------
def build_tree(spec_or_recipe: Any) -> py_trees.behaviour.Behaviour:
    """Build the py_trees tree of a `cell.recipes.Recipe` (its ``tree``) or of a NodeSpec; returns the root.

    The behaviours are fresh on every call (build one tree per trial).
    """
    spec = getattr(spec_or_recipe, "tree", spec_or_recipe)
    return _build(spec)


def _build(spec: NodeSpec) -> py_trees.behaviour.Behaviour:
    if isinstance(spec, SkillSpec):
        return skill(spec.skill, spec.params, name=spec.name)
    if isinstance(spec, CompositeSpec):
        children = [_build(c) for c in spec.children]
        if spec.kind == "sequence":
            return sequence(spec.name, *children, memory=spec.memory)
        if spec.kind == "selector":
            return selector(spec.name, *children, memory=spec.memory)
        if spec.kind == "parallel":
            # indices, not names: sibling names may have been made unique by now
            return parallel(spec.name, *children, policy=spec.policy or "", selected=list(spec.selected),
                            synchronise=spec.synchronise)
    if isinstance(spec, DecoratorSpec):
        child = _build(spec.child)
        if spec.kind == "retry":
            return retry(child, spec.attempts, name=spec.name)
        if spec.kind == "timeout":
            return timeout(child, spec.seconds, name=spec.name)
        if spec.kind == "repeat":
            return repeat(child, spec.count, name=spec.name)
        if spec.kind == "inverter":
            return inverter(child, name=spec.name)
    raise TypeError(f"not a tree spec: {spec!r}")


def setup_tree(root: py_trees.behaviour.Behaviour, **kwargs: Any) -> None:
    """Call ``setup(**kwargs)`` on every node of the tree (``cell=``, ``sink=``, …), root first."""
    for node in root.iterate():
        node.setup(**kwargs)


def skills_of(root: py_trees.behaviour.Behaviour) -> list[Skill]:
    """Every skill leaf of a tree, in tick order."""
    return [n for n in _preorder(root) if isinstance(n, Skill)]


def _preorder(node: py_trees.behaviour.Behaviour):
    yield node
    for c in node.children:
        yield from _preorder(c)


# --------------------------------------------------------------------------------------------------
# Drawing
# --------------------------------------------------------------------------------------------------
def _value_text(v: Any) -> str:
    if isinstance(v, str) and v and all(ch.isalnum() or ch in "_-./" for ch in v):
        return v
    return json.dumps(v, default=str)


def node_kind(node: py_trees.behaviour.Behaviour) -> str:
    """'sequence', 'retry', …, or 'skill' (or the py_trees class name for foreign behaviours)."""
    if isinstance(node, Skill):
        return "skill"
    return getattr(node, "kind", type(node).__name__)


def _skill_settings(node: Skill) -> list[str]:
    """'key=value' for each parameter the recipe set (defaults left out), in the model's field order."""
    order = list(type(node.params).model_fields)
    fields = sorted(node.params.model_fields_set, key=order.index)
    return [f"{k}={_value_text(getattr(node.params, k))}" for k in fields]


def describe(node: py_trees.behaviour.Behaviour) -> tuple[str, str | None, str]:
    """(what it is, its name when it differs from the default, its settings) — for drawings."""
    kind = node_kind(node)
    if isinstance(node, Skill):
        base = node.skill_name
        settings = " ".join(_skill_settings(node))
        name = None if node.name == base else node.name
        return base, name, settings
    settings = ""
    if kind == "retry":
        settings = f"×{node.attempts}"
    elif kind == "repeat":
        settings = f"×{node.count}"
    elif kind == "timeout":
        settings = f"{node.seconds:g} s"
    elif kind == "parallel":
        settings = getattr(node, "policy_name", "")
    elif kind in ("sequence", "selector") and not getattr(node, "memory", True):
        settings = "memory: false"
    return kind, (None if node.name == kind else node.name), settings


def node_label(node: py_trees.behaviour.Behaviour) -> str:
    """One line for a node in a text drawing: what it is, its name (quoted) when not the default, its settings
    — e.g. ``retry "grasp twice" ×2`` or ``move_to pose=home``."""
    what, name, settings = describe(node)
    parts = [what]
    if name:
        parts.append(json.dumps(name, ensure_ascii=False))
    if settings:
        parts.append(settings)
    return " ".join(parts)


def render_text(root: py_trees.behaviour.Behaviour) -> str:
    """The tree as indented unicode text, one node a line, with skill parameters."""
    lines: list[str] = []

    def walk(node, prefix: str, is_last: bool, is_root: bool) -> None:
        if is_root:
            lines.append(node_label(node))
            child_prefix = ""
        else:
            lines.append(prefix + ("└── " if is_last else "├── ") + node_label(node))
            child_prefix = prefix + ("    " if is_last else "│   ")
        for i, c in enumerate(node.children):
            walk(c, child_prefix, i == len(node.children) - 1, False)

    walk(root, "", True, True)
    return "\n".join(lines) + "\n"


_DOT_STYLE = {
    "sequence": dict(shape="box", style="filled", fillcolor="orange"),
    "selector": dict(shape="octagon", style="filled", fillcolor="cyan"),
    "parallel": dict(shape="parallelogram", style="filled", fillcolor="gold"),
    "skill": dict(shape="ellipse", style="filled", fillcolor="gray90"),
}
_DECORATOR_STYLE = dict(shape="ellipse", style="filled", fillcolor="ghostwhite")


def render_dot(root: py_trees.behaviour.Behaviour):
    """The tree as a pydot graph (``.to_string()`` for dot text; ``.create(format='svg')`` needs Graphviz)."""
    import pydot

    graph = pydot.Dot(graph_type="digraph", ordering="out", fontname="Helvetica")
    graph.set_node_defaults(fontname="Helvetica", fontsize="11")
    counter = [0]

    def esc(text: str) -> str:
        return text.replace("\\", "\\\\").replace('"', '\\"')

    def add(node) -> str:
        node_id = f"n{counter[0]}"
        counter[0] += 1
        what, name, settings = describe(node)
        lines = [name] if name else []
        if node_kind(node) == "skill":  # one parameter a line keeps wide leaves readable
            lines += [what, *_skill_settings(node)]
        else:
            lines.append(f"{what} {settings}".strip())
        style = _DOT_STYLE.get(node_kind(node), _DECORATOR_STYLE)
        graph.add_node(pydot.Node(node_id, label='"' + "\\n".join(esc(x) for x in lines) + '"', **style))
        for c in node.children:
            graph.add_edge(pydot.Edge(node_id, add(c)))
        return node_id

    add(root)
    return graph
