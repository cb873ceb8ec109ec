"""Recipes: YAML files → a validated `Recipe` whose tree spec `skills.builder.build_tree` turns into py_trees.

A recipe names a cell, a number of trials, parameters and a behaviour tree (ARCHITECTURE.md "Recipes")::

    name: insert-wire
    cell: cells/sim.yaml
    trials: 20
    params: {grasp_distance: 0.03}
    tree:
      sequence:
        name: insert wire
        children:
          - skill: scan_cable
            with: {views: 5}
          - retry: {attempts: 2, child: {skill: grasp, with: {distance_from_tip: $grasp_distance}}}
          - include: subtrees/insert.yaml
            with: {hole: terminal_1}

Everything is checked here, before anything moves, and *every* problem of the file and its includes is
reported at once in one `RecipeError`, one line each: ``FILE:LINE: key.path: what is wrong``. Line numbers
come from the YAML source: the file is composed into nodes (``yaml.compose``) and walked by our own
constructor, which keeps the line of every key and value (`LMap`, `LSeq`).

Parameters: ``$name`` as a whole value is replaced by the parameter's value (its YAML type kept); ``$$x`` is
the literal string ``$x``. A recipe's parameters are its ``params:``; an included sub-tree sees only its own
``params:`` (defaults) overridden by the include's ``with:`` — scopes do not leak between files.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from cell.config import resolve_cell_path
from cell.errors import ConfigError, RecipeError
from skills import registry
from skills.builder import (
    COMPOSITE_KINDS,
    DECORATOR_KINDS,
    PARALLEL_POLICIES,
    CompositeSpec,
    DecoratorSpec,
    NodeSpec,
    SkillSpec,
)

__all__ = ["Recipe", "load_recipe", "parse_param_overrides", "LMap", "LSeq"]

RECIPE_KEYS = ("name", "description", "cell", "trials", "params", "tree")
SUBTREE_KEYS = ("description", "params", "tree")
DEFAULT_CELL = "sim"
NODE_KINDS = (*COMPOSITE_KINDS, *DECORATOR_KINDS, "skill", "include")
_LEAF_KEYS = {"skill": ("skill", "with", "name"), "include": ("include", "with", "name")}
_COMPOSITE_KEYS = {
    "sequence": ("name", "children", "memory"),
    "selector": ("name", "children", "memory"),
    "parallel": ("name", "children", "policy", "selected", "synchronise"),
}
#: decorator kind → (its numeric option, or None) ; every decorator also takes ``name`` and ``child``
_DECORATOR_OPTION = {"retry": "attempts", "timeout": "seconds", "repeat": "count", "inverter": None}
_OPTION_HELP = {
    "attempts": "how many times to run the child in total, a whole number ≥ 1",
    "seconds": "cell-clock seconds before the child is interrupted, a number > 0",
    "count": "how many successful runs of the child, a whole number ≥ 1",
}
_PARAM_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


# --------------------------------------------------------------------------------------------------
# YAML with line numbers
# --------------------------------------------------------------------------------------------------
class LMap(dict):
    """A YAML mapping that remembers the 1-based source line of itself, of each key and of each value."""

    def __init__(self, *args: Any, line: int = 0, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.line = line
        self.key_lines: dict[Any, int] = {}
        self.value_lines: dict[Any, int] = {}

    def key_line(self, key: Any) -> int:
        return self.key_lines.get(key, self.line)

    def value_line(self, key: Any) -> int:
        return self.value_lines.get(key, self.key_line(key))


class LSeq(list):
    """A YAML sequence that remembers the 1-based source line of itself and of each item."""

    def __init__(self, *args: Any, line: int = 0):
        super().__init__(*args)
        self.line = line
        self.item_lines: list[int] = []

    def item_line(self, index: int) -> int:
        return self.item_lines[index] if 0 <= index < len(self.item_lines) else self.line


KeyPath = tuple  # a key path: str keys and int indices, e.g. ("tree", "sequence", "children", 0)


def format_path(path: KeyPath) -> str:
    """("tree", "sequence", "children", 0, "skill") → 'tree.sequence.children[0].skill'."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "<document>"


def _line(node: yaml.Node) -> int:
    return node.start_mark.line + 1


def _construct(node: yaml.Node, loader: yaml.SafeLoader, path: KeyPath, problems: list[tuple[int, KeyPath, str]],
               stack: tuple[int, ...] = ()) -> Any:
    """Turn a composed YAML node into LMap/LSeq/plain scalars, noting duplicate keys, bad tags, alias loops."""
    if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
        if id(node) in stack:
            problems.append((_line(node), path, "an alias refers to a mapping or list that contains it"))
            return None
        stack = (*stack, id(node))
    if isinstance(node, yaml.MappingNode):
        try:
            loader.flatten_mapping(node)  # `<<: *anchor` merge keys
        except yaml.YAMLError as e:
            problems.append((_line(node), path, f"bad merge key: {getattr(e, 'problem', e)}"))
        out = LMap(line=_line(node))
        for key_node, value_node in node.value:
            key = _construct(key_node, loader, path, problems, stack)
            if isinstance(key, (dict, list)):
                problems.append((_line(key_node), path, "a key must be a plain name, not a mapping or a list"))
                continue
            if key in out:
                problems.append((_line(key_node), (*path, key),
                                 f"duplicate key (first written on line {out.key_lines[key]})"))
                continue
            out[key] = _construct(value_node, loader, (*path, key), problems, stack)
            out.key_lines[key] = _line(key_node)
            out.value_lines[key] = _line(value_node)
        return out
    if isinstance(node, yaml.SequenceNode):
        out_seq = LSeq(line=_line(node))
        for i, item in enumerate(node.value):
            out_seq.append(_construct(item, loader, (*path, i), problems, stack))
            out_seq.item_lines.append(_line(item))
        return out_seq
    try:
        return loader.construct_object(node, deep=True)
    except yaml.YAMLError as e:
        problems.append((_line(node), path, f"cannot read this value: {getattr(e, 'problem', e)}"))
        return None


def parse_yaml(text: str | bytes) -> tuple[Any, list[tuple[int, KeyPath, str]]]:
    """Parse one YAML document into located data. Returns (data, problems as (line, key path, message))."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
        line = mark.line + 1 if mark is not None else 1
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        context = getattr(e, "context", None)
        what = f"{context}, {problem}" if context else problem
        return None, [(line, (), f"not valid YAML: {what}")]
    finally:
        loader.dispose()
    if node is None:
        return None, []
    problems: list[tuple[int, KeyPath, str]] = []
    return _construct(node, loader, (), problems), problems


# --------------------------------------------------------------------------------------------------
# The recipe
# --------------------------------------------------------------------------------------------------
@dataclass
class Recipe:
    """A validated recipe, ready to build (`skills.builder.build_tree(recipe)`) and run.

    ``cell`` is the reference as written, ``cell_path`` the resolved file. ``params`` are the effective
    parameters (``overrides`` applied). ``tree`` is the resolved spec: includes inlined, ``$params``
    substituted and every skill's ``with:`` validated into its pydantic ``Params`` instance.
    ``content_hash`` is the sha256 over the bytes of the recipe file and of every included file.
    """

    name: str
    description: str
    path: Path
    cell: str
    cell_path: Path
    trials: int
    params: dict[str, Any]
    tree: NodeSpec
    content_hash: str
    includes: list[Path] = field(default_factory=list)  # every included file, in first-use order
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass
class _File:
    path: Path  # resolved
    display: str  # as shown in error lines
    raw: bytes
    data: Any


@dataclass
class _Scope:
    """Where a node is read: which file, with which parameters, through which chain of includes."""

    file: _File
    params: dict[str, Any]
    chain: tuple[Path, ...]
    via: str = ""  # "recipe.yaml:12" of the include that brought this file in


class _MissingType:
    def __repr__(self) -> str:
        return "<missing>"


_MISSING = _MissingType()


def _display(path: Path) -> str:
    """A path as the user should read it: relative to the cwd when below it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _close(word: Any, choices: Any) -> str:
    matches = difflib.get_close_matches(str(word), [str(c) for c in choices], n=3, cutoff=0.6)
    if not matches:
        return ""
    return " (did you mean " + " or ".join(repr(m) for m in matches) + "?)"


def _a(word: str) -> str:
    return ("an " if word[:1] in "aeiou" else "a ") + word


def _type_name(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return f"{type(value).__name__} {value!r}"


class _Loader:
    """One `load_recipe` call: collects every error, caches parsed files, records included files."""

    def __init__(self) -> None:
        self.errors: list[str] = []
        self._order: dict[str, tuple[int, int, int]] = {}  # error line → (file first seen, line, found)
        self._file_order: dict[str, int] = {}
        self.files: dict[Path, _File | None] = {}
        self.included: list[Path] = []
        self.skills = registry.all_skills()

    # --- errors ---------------------------------------------------------------------------------
    def error(self, scope_or_file: _Scope | _File, line: int, path: KeyPath, message: str) -> None:
        if isinstance(scope_or_file, _Scope):
            file, via = scope_or_file.file, scope_or_file.via
        else:
            file, via = scope_or_file, ""
        note = f" (included from {via})" if via else ""
        text = f"{file.display}:{line}: {format_path(path)}: {message}{note}"
        if text not in self._order:
            self.errors.append(text)
            rank = self._file_order.setdefault(file.display, len(self._file_order))
            self._order[text] = (rank, line, len(self._order))

    def sorted_errors(self) -> list[str]:
        """Every error, file by file (in the order they were read), by line."""
        return sorted(self.errors, key=self._order.__getitem__)

    # --- files ----------------------------------------------------------------------------------
    def read(self, path: Path, display: str) -> _File | None:
        """Read and parse a file once; its YAML problems are reported on first read."""
        path = path.resolve()
        if path in self.files:
            return self.files[path]
        raw = path.read_bytes()
        self._file_order.setdefault(display, len(self._file_order))
        f = _File(path=path, display=display, raw=raw, data=None)
        data, problems = parse_yaml(raw)
        for line, kpath, message in problems:
            self.error(f, line, kpath, message)
        if problems and data is None:
            self.files[path] = None
            return None
        f.data = data
        self.files[path] = f
        return f

    # --- parameters -----------------------------------------------------------------------------
    def subst(self, value: Any, scope: _Scope, line: int, path: KeyPath) -> Any:
        """Replace ``$name`` (whole values, at any depth) by the parameter; ``$$x`` → '$x'.

        An undefined parameter is reported and comes back as `_MISSING` (in place, at any depth).
        """
        if isinstance(value, str) and value.startswith("$"):
            if value.startswith("$$"):
                return value[1:]
            name = value[1:]
            if not _PARAM_NAME.match(name):
                self.error(scope, line, path, f"{value!r} is not a parameter reference ($ then a name); "
                                              f"write ${value} for a literal {value!r}")
                return _MISSING
            if name not in scope.params:
                defined = ", ".join(sorted(scope.params)) or "none"
                self.error(scope, line, path, f"undefined parameter ${name}{_close(name, scope.params)}; "
                                              f"defined here: {defined}")
                return _MISSING
            return copy.deepcopy(scope.params[name])
        if isinstance(value, LMap):
            out = LMap(line=value.line)
            for k, v in value.items():
                out[k] = self.subst(v, scope, value.value_line(k), (*path, k))
                out.key_lines[k] = value.key_line(k)
                out.value_lines[k] = value.value_line(k)
            return out
        if isinstance(value, LSeq):
            out_seq = LSeq(line=value.line)
            for i, v in enumerate(value):
                out_seq.append(self.subst(v, scope, value.item_line(i), (*path, i)))
                out_seq.item_lines.append(value.item_line(i))
            return out_seq
        return value

    # --- tree nodes -----------------------------------------------------------------------------
    def node(self, value: Any, line: int, path: KeyPath, scope: _Scope) -> NodeSpec | None:
        """Validate one tree node (and its subtree); None when it is too broken to build."""
        if not isinstance(value, LMap):
            self.error(scope, line, path, f"a tree node is a mapping with one of {', '.join(NODE_KINDS)}; "
                                          f"got {_type_name(value)}")
            return None
        kinds = [k for k in value if k in NODE_KINDS]
        if not kinds:
            keys = ", ".join(repr(k) for k in value) or "nothing"
            hints = "".join(_close(k, NODE_KINDS) for k in value)
            self.error(scope, line, path, f"not a tree node: expected one of {', '.join(NODE_KINDS)}, "
                                          f"found {keys}{hints}")
            return None
        if len(kinds) > 1:
            self.error(scope, value.key_line(kinds[1]), path,
                       f"one node per mapping: found both {kinds[0]!r} and {kinds[1]!r}")
            return None
        kind = kinds[0]
        if kind in _LEAF_KEYS:
            self.unknown_keys(value, _LEAF_KEYS[kind], path, scope, what=f"a {kind} node")
            if kind == "skill":
                return self.skill(value, path, scope)
            return self.include(value, path, scope)
        for k in value:
            if k != kind:
                inside = " (put it inside the node's mapping)" if k in ("name", "children", "child") else ""
                self.error(scope, value.key_line(k), (*path, k),
                           f"unknown key beside {kind!r}{inside}{_close(k, NODE_KINDS) if not inside else ''}")
        body = value[kind]
        body_path = (*path, kind)
        body_line = value.value_line(kind)
        if body is None:
            body = LMap(line=body_line)
        if not isinstance(body, LMap):
            needs = "children" if kind in COMPOSITE_KINDS else "child"
            self.error(scope, body_line, body_path, f"{_a(kind)} is a mapping with {needs}; got {_type_name(body)}")
            return None
        kind_line = value.key_line(kind)  # where "missing …" problems of this node are reported
        if kind in COMPOSITE_KINDS:
            return self.composite(kind, body, body_path, scope, kind_line)
        return self.decorator(kind, body, body_path, scope, kind_line)

    def unknown_keys(self, value: LMap, allowed: tuple[str, ...], path: KeyPath, scope: _Scope, what: str) -> None:
        for k in value:
            if k not in allowed:
                self.error(scope, value.key_line(k), (*path, k),
                           f"unknown key in {what}{_close(k, allowed)}; allowed: {', '.join(allowed)}")

    def name_of(self, body: LMap, path: KeyPath, scope: _Scope) -> str | None:
        if "name" not in body:
            return None
        name = self.subst(body["name"], scope, body.value_line("name"), (*path, "name"))
        if name is _MISSING:
            return None
        if not isinstance(name, str) or not name.strip():
            self.error(scope, body.value_line("name"), (*path, "name"),
                       f"a node name is a non-empty string; got {_type_name(name)}")
            return None
        return name

    def option(self, body: LMap, key: str, path: KeyPath, scope: _Scope, kind: type, minimum: float,
               strict: bool) -> Any:
        """A numeric decorator option: ``kind`` int or float, ≥ / > ``minimum``; None (reported) when bad."""
        value = self.subst(body[key], scope, body.value_line(key), (*path, key))
        if value is _MISSING:
            return None
        ok_type = (isinstance(value, int) if kind is int else isinstance(value, (int, float))) \
            and not isinstance(value, bool)
        ok = ok_type and (value > minimum if strict else value >= minimum)
        if not ok:
            self.error(scope, body.value_line(key), (*path, key), f"{key} is {_OPTION_HELP[key]}; got "
                                                                  f"{_type_name(value)}")
            return None
        return kind(value)

    def flag(self, body: LMap, key: str, path: KeyPath, scope: _Scope, default: bool) -> bool:
        if key not in body:
            return default
        value = self.subst(body[key], scope, body.value_line(key), (*path, key))
        if value is _MISSING:
            return default
        if not isinstance(value, bool):
            self.error(scope, body.value_line(key), (*path, key), f"{key} is true or false; got {_type_name(value)}")
            return default
        return value

    def composite(self, kind: str, body: LMap, path: KeyPath, scope: _Scope, line: int) -> CompositeSpec | None:
        self.unknown_keys(body, _COMPOSITE_KEYS[kind], path, scope, what=f"a {kind}")
        name = self.name_of(body, path, scope)
        memory = self.flag(body, "memory", path, scope, True) if kind != "parallel" else True
        synchronise = self.flag(body, "synchronise", path, scope, True) if kind == "parallel" else True
        children: list[NodeSpec] = []
        broken = False
        if "children" not in body:
            self.error(scope, line, path, f"a {kind} needs children: a list of at least one node")
            broken = True
        elif not isinstance(body["children"], LSeq):
            self.error(scope, body.value_line("children"), (*path, "children"),
                       f"children is a list of nodes; got {_type_name(body['children'])}")
            broken = True
        elif not body["children"]:
            self.error(scope, body.value_line("children"), (*path, "children"),
                       f"a {kind} needs at least one child")
            broken = True
        else:
            seq = body["children"]
            for i, child in enumerate(seq):
                spec = self.node(child, seq.item_line(i), (*path, "children", i), scope)
                if spec is None:
                    broken = True
                else:
                    children.append(spec)
        policy, selected = None, []
        if kind == "parallel":
            policy, selected, ok = self.parallel_policy(body, path, scope, children if not broken else None, line)
            broken = broken or not ok
        if broken:
            return None
        return CompositeSpec(kind=kind, name=name or kind, children=children, memory=memory, policy=policy,
                             selected=selected, synchronise=synchronise,
                             source=f"{scope.file.display}:{body.line}")

    def parallel_policy(self, body: LMap, path: KeyPath, scope: _Scope,
                        children: list[NodeSpec] | None, line: int) -> tuple[str | None, list[int], bool]:
        choices = ", ".join(PARALLEL_POLICIES)
        if "policy" not in body:
            self.error(scope, line, path, f"a parallel needs an explicit policy: one of {choices}")
            return None, [], False
        policy = self.subst(body["policy"], scope, body.value_line("policy"), (*path, "policy"))
        if policy is _MISSING:
            return None, [], False
        if policy not in PARALLEL_POLICIES:
            self.error(scope, body.value_line("policy"), (*path, "policy"),
                       f"unknown policy {policy!r}{_close(policy, PARALLEL_POLICIES)}; one of {choices}")
            return None, [], False
        if policy != "success_on_selected":
            if "selected" in body:
                self.error(scope, body.key_line("selected"), (*path, "selected"),
                           "selected is only for policy success_on_selected")
                return policy, [], False
            return policy, [], True
        if "selected" not in body:
            self.error(scope, body.key_line("policy"), (*path, "policy"),
                       "success_on_selected needs 'selected': a list of child names or indices")
            return policy, [], False
        raw = body["selected"]
        sel_line = body.value_line("selected")
        if not isinstance(raw, LSeq) or not raw:
            self.error(scope, sel_line, (*path, "selected"),
                       f"selected is a non-empty list of child names or indices; got {_type_name(raw)}")
            return policy, [], False
        if children is None:
            return policy, [], False
        names = [c.name for c in children]
        indices: list[int] = []
        ok = True
        for i, item in enumerate(raw):
            item = self.subst(item, scope, raw.item_line(i), (*path, "selected", i))
            if isinstance(item, int) and not isinstance(item, bool) and 0 <= item < len(children):
                indices.append(item)
            elif isinstance(item, str) and names.count(item) == 1:
                indices.append(names.index(item))
            elif item is not _MISSING:
                why = "names more than one child; use an index" if isinstance(item, str) and names.count(item) > 1 \
                    else f"is not a child of this parallel{_close(item, names)}; children: {', '.join(names)}"
                self.error(scope, raw.item_line(i), (*path, "selected", i), f"{item!r} {why}")
                ok = False
        return policy, sorted(set(indices)), ok

    def decorator(self, kind: str, body: LMap, path: KeyPath, scope: _Scope, line: int) -> DecoratorSpec | None:
        opt = _DECORATOR_OPTION[kind]
        allowed = ("name", "child") + ((opt,) if opt else ())
        for k in body:
            if k == "children":
                self.error(scope, body.key_line(k), (*path, k),
                           f"{_a(kind)} decorates exactly one node: write 'child: NODE', not 'children'")
            elif k not in allowed:
                self.error(scope, body.key_line(k), (*path, k),
                           f"unknown key in {_a(kind)}{_close(k, allowed)}; allowed: {', '.join(allowed)}")
        name = self.name_of(body, path, scope)
        broken = False
        value = None
        if opt is not None:
            if opt not in body:
                self.error(scope, line, path, f"{_a(kind)} needs {opt!r}: {_OPTION_HELP[opt]}")
                broken = True
            elif opt == "seconds":
                value = self.option(body, opt, path, scope, float, 0.0, strict=True)
            else:
                value = self.option(body, opt, path, scope, int, 1, strict=False)
            broken = broken or value is None
        child = None
        if "child" not in body:
            if "children" not in body:
                self.error(scope, line, path, f"{_a(kind)} needs a child: exactly one node under 'child'")
            broken = True
        elif isinstance(body["child"], LSeq):
            self.error(scope, body.value_line("child"), (*path, "child"),
                       f"{_a(kind)} decorates exactly one node, not a list; wrap them in a sequence")
            broken = True
        else:
            child = self.node(body["child"], body.value_line("child"), (*path, "child"), scope)
            broken = broken or child is None
        if broken:
            return None
        assert child is not None
        spec = DecoratorSpec(kind=kind, name=name or kind, child=child, source=f"{scope.file.display}:{body.line}")
        if opt is not None:
            setattr(spec, opt, value)
        return spec

    def skill(self, value: LMap, path: KeyPath, scope: _Scope) -> SkillSpec | None:
        skill_name = value["skill"]
        skill_line = value.value_line("skill")
        if not isinstance(skill_name, str):
            self.error(scope, skill_line, (*path, "skill"), f"a skill name is a string; got {_type_name(skill_name)}")
            return None
        name = self.name_of(value, path, scope)
        cls = self.skills.get(skill_name)
        if cls is None:
            self.error(scope, skill_line, (*path, "skill"),
                       f"unknown skill {skill_name!r}{_close(skill_name, self.skills)}; `cell skills` lists them")
            return None
        raw = value.get("with")
        with_line = value.key_line("with") if "with" in value else value.key_line("skill")
        if raw is None:
            raw = LMap(line=with_line)
        if not isinstance(raw, LMap):
            self.error(scope, value.value_line("with"), (*path, "with"),
                       f"with is a mapping of parameter: value; got {_type_name(raw)}")
            return None
        params = self.params_of(cls.Params, raw, with_line, (*path, "with"), scope, f"skill {skill_name!r}")
        if params is None:
            return None
        return SkillSpec(skill=skill_name, params=params, name=name or skill_name,
                         source=f"{scope.file.display}:{value.line}")

    def params_of(self, model: type[BaseModel], raw: LMap, with_line: int, path: KeyPath, scope: _Scope,
                  what: str) -> BaseModel | None:
        """Validate a ``with:`` mapping against a pydantic model; every problem at the line of its key."""
        accepted: dict[str, str] = {}
        for fname, finfo in model.model_fields.items():
            accepted[fname] = fname
            if finfo.alias:
                accepted[finfo.alias] = fname
        ok = True
        given: dict[str, Any] = {}
        skipped: set[str] = set()
        for k in raw:
            if k not in accepted:
                names = ", ".join(model.model_fields) or "none"
                self.error(scope, raw.key_line(k), (*path, k),
                           f"{what} has no parameter {k!r}{_close(k, accepted)}; its parameters: {names}")
                ok = False
                continue
            v = self.subst(raw[k], scope, raw.value_line(k), (*path, k))
            if v is _MISSING or _contains_missing(v):
                skipped.add(k)
                ok = False
                continue
            given[k] = v
        try:
            instance = model.model_validate(_plain(given))
        except ValidationError as e:
            for err in e.errors():
                loc = err.get("loc", ())
                if err.get("type") == "extra_forbidden" or (loc and loc[0] in skipped):
                    continue
                if err.get("type") == "missing" and len(loc) == 1:
                    field_ = model.model_fields.get(str(loc[0]))
                    typ = _annotation_name(field_.annotation) if field_ is not None else "?"
                    self.error(scope, with_line, (*path, *loc), f"missing required parameter of {what} ({typ})")
                    continue
                line, note = _locate(raw, loc, with_line)
                got = f" (got {err['input']!r})" if "input" in err and not isinstance(err["input"], dict) else ""
                self.error(scope, line, (*path, *loc), f"{err['msg']}{got}{note}")
            return None
        return instance if ok else None

    def include(self, value: LMap, path: KeyPath, scope: _Scope) -> NodeSpec | None:
        ref_line = value.value_line("include")
        ref = self.subst(value["include"], scope, ref_line, (*path, "include"))
        if ref is _MISSING:
            return None
        if not isinstance(ref, str) or not ref:
            self.error(scope, ref_line, (*path, "include"), f"include is a file path; got {_type_name(ref)}")
            return None
        name = self.name_of(value, path, scope)
        target = (scope.file.path.parent / ref).resolve()
        if not target.is_file():
            self.error(scope, ref_line, (*path, "include"), f"include file not found: {ref} (looked for {target})")
            return None
        if target in scope.chain:
            chain = [*scope.chain[scope.chain.index(target):], target]
            self.error(scope, ref_line, (*path, "include"),
                       "include cycle: " + " → ".join(_display(p) for p in chain))
            return None
        if target not in self.included:
            self.included.append(target)
        sub = self.read(target, _display(target))
        if sub is None:
            return None
        data = sub.data
        if not isinstance(data, LMap):
            self.error(sub, 1, (), "a sub-tree file is a mapping with params (defaults) and tree")
            return None
        for k in data:
            if k in ("name", "cell", "trials"):
                self.error(sub, data.key_line(k), (k,),
                           f"a sub-tree file may not have {k!r} (it belongs to the recipe that includes it)")
            elif k not in SUBTREE_KEYS:
                self.error(sub, data.key_line(k), (k,),
                           f"unknown key in a sub-tree file{_close(k, SUBTREE_KEYS)}; allowed: {', '.join(SUBTREE_KEYS)}")
        defaults = self.param_block(data, sub)
        if defaults is None:
            return None
        params = dict(defaults)
        raw_with = value.get("with")
        if raw_with is not None and not isinstance(raw_with, LMap):
            self.error(scope, value.value_line("with"), (*path, "with"),
                       f"with is a mapping of parameter: value; got {_type_name(raw_with)}")
            return None
        for k, v in (raw_with or {}).items():
            if k not in defaults:
                self.error(scope, raw_with.key_line(k), (*path, "with", k),
                           f"{_display(target)} has no parameter {k!r}{_close(k, defaults)}; "
                           f"its params: {', '.join(defaults) or 'none'}")
                continue
            v = self.subst(v, scope, raw_with.value_line(k), (*path, "with", k))
            if v is not _MISSING:
                params[k] = v
        if "tree" not in data:
            self.error(sub, data.line, (), "a sub-tree file needs a tree")
            return None
        inner = _Scope(file=sub, params=params, chain=(*scope.chain, target),
                       via=f"{scope.file.display}:{ref_line}")
        spec = self.node(data["tree"], data.value_line("tree"), ("tree",), inner)
        if spec is not None and name:
            spec.name = name
        return spec

    def param_block(self, data: LMap, file: _File) -> dict[str, Any] | None:
        """The ``params:`` of a recipe or sub-tree file, bad names reported and left out; None if not a mapping."""
        raw = data.get("params")
        if raw is None:
            return {}
        if not isinstance(raw, LMap):
            self.error(file, data.value_line("params"), ("params",),
                       f"params is a mapping of name: value; got {_type_name(raw)}")
            return None
        good = {}
        for k, v in raw.items():
            if not isinstance(k, str) or not _PARAM_NAME.match(k):
                self.error(file, raw.key_line(k), ("params", k),
                           "a parameter name is letters, digits and _ (not starting with a digit)")
            else:
                good[k] = v
        return good


def _contains_missing(value: Any) -> bool:
    if value is _MISSING:
        return True
    if isinstance(value, dict):
        return any(_contains_missing(v) for v in value.values())
    if isinstance(value, list):
        return any(_contains_missing(v) for v in value)
    return False


def _plain(value: Any) -> Any:
    """LMap/LSeq → dict/list (what pydantic and the skills should see)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def _locate(raw: Any, loc: tuple, default: int) -> tuple[int, str]:
    """The source line of a pydantic error location inside the written ``with:`` mapping.

    Walks the located data as deep as it goes; stopping at a ``$param`` reference names it in the note.
    """
    line = default
    node = raw
    for part in loc:
        if isinstance(node, LMap) and part in node:
            line = node.value_line(part)
            node = node[part]
        elif isinstance(node, LSeq) and isinstance(part, int) and 0 <= part < len(node):
            line = node.item_line(part)
            node = node[part]
        else:
            break
        if isinstance(node, str) and node.startswith("$") and not node.startswith("$$"):
            return line, f" (value of {node})"
    return line, ""


def _annotation_name(annotation: Any) -> str:
    if isinstance(annotation, type):
        return annotation.__name__
    return str(annotation).replace("typing.", "")


def parse_param_overrides(items: list[str] | tuple[str, ...], source: str = "--param") -> dict[str, Any]:
    """``["grasp_distance=0.02", "mode=fast"]`` (as from ``--param``) → {name: YAML-typed value}.

    Raises RecipeError naming the bad item and where it came from (`source`: the option, or the TUI's box).
    """
    out: dict[str, Any] = {}
    errors = []
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not _PARAM_NAME.match(name):
            errors.append(f"{source} {item!r}: write NAME=VALUE (VALUE in YAML: 0.02, true, [1, 2], text)")
            continue
        try:
            out[name] = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError as e:
            errors.append(f"{source} {item!r}: the value is not valid YAML: {getattr(e, 'problem', e)}")
    if errors:
        raise RecipeError(errors)
    return out


def load_recipe(path: str | Path, *, overrides: dict[str, Any] | None = None) -> Recipe:
    """Load and validate a recipe file (and its includes) into a `Recipe`.

    Args:
        path: the recipe YAML file.
        overrides: values that replace entries of ``params`` (sweeps, ``--param``); each must name an
            existing parameter and is validated where it is used, like the file's own values.

    Raises:
        RecipeError: with every problem found, one ``FILE:LINE: key.path: what is wrong`` line each.
    """
    path = Path(path)
    display = str(path) if not path.is_absolute() else _display(path)
    if not path.is_file():
        what = "is a directory, not a recipe file" if path.is_dir() else "recipe file not found"
        raise RecipeError([f"{display}: {what}"])
    loader = _Loader()
    f = loader.read(path, display)
    if f is None:
        raise RecipeError(loader.sorted_errors())
    data = f.data
    if data is None:
        raise RecipeError([f"{display}:1: <document>: the file is empty; a recipe needs at least name and tree"])
    if not isinstance(data, LMap):
        raise RecipeError([*loader.sorted_errors(), f"{display}:{getattr(data, 'line', 1)}: <document>: a recipe is a mapping "
                                           f"with {', '.join(RECIPE_KEYS)}; got {_type_name(data)}"])
    scope = _Scope(file=f, params={}, chain=(f.path,))

    for k in data:
        if k not in RECIPE_KEYS:
            loader.error(f, data.key_line(k), (k,), f"unknown key{_close(k, RECIPE_KEYS)}; a recipe has: "
                                                    f"{', '.join(RECIPE_KEYS)}")

    name = data.get("name")
    if "name" not in data:
        loader.error(f, data.line, ("name",), "missing: every recipe has a name")
    elif not isinstance(name, str) or not name.strip():
        loader.error(f, data.value_line("name"), ("name",), f"a recipe name is a non-empty string; got {_type_name(name)}")

    description = data.get("description", "")
    if description is None:
        description = ""
    if not isinstance(description, str):
        loader.error(f, data.value_line("description"), ("description",),
                     f"description is text; got {_type_name(description)}")

    trials = data.get("trials", 1)
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        loader.error(f, data.value_line("trials"), ("trials",), f"trials is a whole number ≥ 1; got {_type_name(trials)}")

    cell_ref = data.get("cell", DEFAULT_CELL)
    cell_path = None
    if not isinstance(cell_ref, str) or not cell_ref:
        loader.error(f, data.value_line("cell"), ("cell",), f"cell is a cell-config path or name; got {_type_name(cell_ref)}")
    else:
        try:
            cell_path = resolve_cell_path(cell_ref, relative_to=f.path.parent)
        except ConfigError:
            where = data.value_line("cell") if "cell" in data else data.line
            loader.error(f, where, ("cell",), f"cell config {cell_ref!r} not found (a path relative to the recipe, "
                                              f"or a name in recipes/cells/)")

    params = loader.param_block(data, f)
    effective = dict(params or {})
    for k, v in (overrides or {}).items():
        if params is not None and k not in params:
            loader.error(f, data.key_line("params") if "params" in data else data.line, ("params", k),
                         f"cannot override {k!r}: the recipe has no such parameter{_close(k, params)}; "
                         f"its params: {', '.join(params) or 'none'}")
        else:
            effective[k] = v
    scope.params = effective

    tree = None
    if "tree" not in data:
        loader.error(f, data.line, ("tree",), "missing: every recipe has a tree")
    else:
        tree = loader.node(data["tree"], data.value_line("tree"), ("tree",), scope)

    if loader.errors:
        raise RecipeError(loader.sorted_errors())
    assert tree is not None and cell_path is not None
    digest = hashlib.sha256(f.raw)
    for inc in loader.included:
        digest.update(loader.files[inc].raw)  # type: ignore[union-attr]
    return Recipe(name=name, description=description, path=f.path, cell=cell_ref, cell_path=cell_path,
                  trials=trials, params=_plain(effective), tree=tree, content_hash=digest.hexdigest(),
                  includes=list(loader.included), overrides=dict(overrides or {}))
