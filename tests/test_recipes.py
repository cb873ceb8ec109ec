"""Recipe loading and validation: every error kind with its exact FILE:LINE and key path; includes, params,
overrides, content hash; `cell check` through click's CliRunner."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from pydantic import BaseModel, Field

from cell.cli import cli
from cell.errors import RecipeError
from cell.recipes import load_recipe, parse_param_overrides
from skills.base import Skill
from skills.builder import CompositeSpec, DecoratorSpec, SkillSpec
from skills.registry import register

DATA = Path(__file__).resolve().parent / "data" / "recipes"


@register("_test_move")
class _TestMove(Skill):
    """Move to a named pose (test-only skill)."""

    class Params(BaseModel):
        pose: str
        speed: float = 0.25
        offsets: list[float] = [0.0, 0.0, 0.0]

    def run(self):
        yield


@register("_test_grip")
class _TestGrip(Skill):
    """Set the gripper opening (test-only skill)."""

    class Params(BaseModel):
        width: float = Field(0.05, ge=0)

    def run(self):
        yield


@pytest.fixture(autouse=True)
def in_data_dir(monkeypatch):
    """Error lines name files as given, relative to the cwd: run from the fixture folder."""
    monkeypatch.chdir(DATA)


def errors_of(path: str, **kwargs) -> list[tuple[str, int, str, str]]:
    """The (file, line, key path, message) of every error of a recipe that must fail."""
    with pytest.raises(RecipeError) as info:
        load_recipe(path, **kwargs)
    out = []
    for e in info.value.errors:
        file, line, rest = e.split(":", 2)
        key, msg = rest.strip().split(": ", 1)
        out.append((file, int(line), key, msg))
    return out


def where(errors) -> list[tuple[str, int, str]]:
    return [(f, line, key) for f, line, key, _ in errors]


# --- every error kind ---------------------------------------------------------------------------

def test_bad_yaml_reports_the_line():
    errs = errors_of("bad_yaml.yaml")
    assert where(errs) == [("bad_yaml.yaml", 8, "<document>")]
    assert "not valid YAML" in errs[0][3] and "flow mapping" in errs[0][3]


def test_unknown_keys_at_every_level_with_suggestions():
    errs = errors_of("unknown_keys.yaml")
    assert where(errs) == [
        ("unknown_keys.yaml", 3, "trails"),
        ("unknown_keys.yaml", 7, "tree.sequence.chidren"),
        ("unknown_keys.yaml", 10, "tree.sequence.children[0].wiht"),
        ("unknown_keys.yaml", 14, "tree.sequence.children[1].retry.limit"),
    ]
    assert "did you mean 'trials'?" in errs[0][3]
    assert "did you mean 'children'?" in errs[1][3]
    assert "did you mean 'with'?" in errs[2][3]
    assert "allowed: name, child, attempts" in errs[3][3]


def test_unknown_skill_suggests_close_names():
    errs = errors_of("unknown_skill.yaml")
    assert where(errs) == [("unknown_skill.yaml", 6, "tree.sequence.children[0].skill")]
    assert "unknown skill '_test_mvoe'" in errs[0][3] and "did you mean '_test_move'" in errs[0][3]


def test_skill_params_checked_against_the_pydantic_model():
    errs = errors_of("skill_params.yaml")
    assert where(errs) == [
        ("skill_params.yaml", 9, "tree.sequence.children[0].with.speed"),       # wrong type
        ("skill_params.yaml", 11, "tree.sequence.children[1].with.pose"),       # missing required (at `with:`)
        ("skill_params.yaml", 15, "tree.sequence.children[2].with.sped"),       # extra key
        ("skill_params.yaml", 18, "tree.sequence.children[3].with.width"),      # constraint (ge=0)
        ("skill_params.yaml", 22, "tree.sequence.children[4].with.offsets[1]"),  # inside a list
    ]
    msgs = [m for *_, m in errs]
    assert "valid number" in msgs[0] and "'fast'" in msgs[0]
    assert "missing required parameter" in msgs[1] and "(str)" in msgs[1]
    assert "no parameter 'sped'" in msgs[2] and "did you mean 'speed'?" in msgs[2]
    assert "greater than or equal to 0" in msgs[3]
    assert "'oops'" in msgs[4]


def test_undefined_params_anywhere_in_the_tree():
    errs = errors_of("undefined_param.yaml")
    assert where(errs) == [
        ("undefined_param.yaml", 8, "tree.sequence.children[0].with.pose"),
        ("undefined_param.yaml", 10, "tree.sequence.children[1].retry.attempts"),
    ]
    assert "undefined parameter $grasp_distanse" in errs[0][3] and "did you mean 'grasp_distance'?" in errs[0][3]
    assert "undefined parameter $tries" in errs[1][3]


def test_missing_include_file():
    errs = errors_of("missing_include.yaml")
    assert where(errs) == [("missing_include.yaml", 7, "tree.sequence.children[1].include")]
    assert "include file not found: subtrees/does_not_exist.yaml" in errs[0][3]


def test_include_cycle_names_the_chain():
    errs = errors_of("include_cycle.yaml")
    assert where(errs) == [("subtrees/cycle_b.yaml", 2, "tree.include")]
    assert "include cycle: subtrees/cycle_a.yaml → subtrees/cycle_b.yaml → subtrees/cycle_a.yaml" in errs[0][3]
    assert "(included from subtrees/cycle_a.yaml:5)" in errs[0][3]


def test_decorators_need_exactly_one_child_and_valid_options():
    errs = errors_of("decorators.yaml")
    assert where(errs) == [
        ("decorators.yaml", 6, "tree.sequence.children[0].retry"),              # no child
        ("decorators.yaml", 10, "tree.sequence.children[1].timeout.children"),  # children, not child
        ("decorators.yaml", 15, "tree.sequence.children[2].repeat.child"),      # a list as child
        ("decorators.yaml", 16, "tree.sequence.children[3].inverter"),          # no child
        ("decorators.yaml", 17, "tree.sequence.children[4].timeout.seconds"),   # seconds: 0
        ("decorators.yaml", 18, "tree.sequence.children[5].repeat"),            # no count
    ]
    assert "needs a child" in errs[0][3]
    assert "not 'children'" in errs[1][3]
    assert "> 0" in errs[4][3]
    assert "needs 'count'" in errs[5][3]


def test_composites_need_children_and_parallel_an_explicit_policy():
    errs = errors_of("composites.yaml")
    assert where(errs) == [
        ("composites.yaml", 9, "tree.sequence.children[0].selector.children"),
        ("composites.yaml", 10, "tree.sequence.children[1].sequence"),
        ("composites.yaml", 12, "tree.sequence.children[2].parallel"),
        ("composites.yaml", 16, "tree.sequence.children[3].parallel.policy"),
    ]
    assert "at least one child" in errs[0][3]
    assert "explicit policy" in errs[2][3]
    assert "unknown policy 'success_on_most'" in errs[3][3]


@pytest.mark.parametrize("path, shown", [("trials.yaml", "int 0"), ("trials_text.yaml", "str 'many'")])
def test_non_positive_or_non_integer_trials(path, shown):
    errs = errors_of(path)
    assert where(errs) == [(path, 3, "trials")]
    assert "≥ 1" in errs[0][3] and shown in errs[0][3]


def test_missing_cell_file_is_an_error_with_its_line():
    errs = errors_of("missing_cell.yaml")
    assert where(errs) == [("missing_cell.yaml", 3, "cell")]
    assert "'cells/nowhere.yaml' not found" in errs[0][3]


def test_subtree_file_may_not_have_recipe_keys_and_include_with_is_checked():
    errs = errors_of("subtree_misuse.yaml")
    assert where(errs) == [
        ("subtree_misuse.yaml", 7, "tree.sequence.children[0].with.widht"),
        ("subtrees/with_recipe_keys.yaml", 1, "name"),
        ("subtrees/with_recipe_keys.yaml", 2, "trials"),
    ]
    assert "did you mean 'width'?" in errs[0][3]


def test_duplicate_keys_are_reported():
    errs = errors_of("duplicate_key.yaml")
    assert where(errs) == [("duplicate_key.yaml", 6, "tree.with")]
    assert "first written on line 5" in errs[0][3]


def test_every_error_of_a_file_at_once_in_line_order():
    errs = errors_of("many_errors.yaml")
    assert where(errs) == [
        ("many_errors.yaml", 3, "trials"),
        ("many_errors.yaml", 5, "colour"),
        ("many_errors.yaml", 10, "tree.sequence.children[0].skill"),
        ("many_errors.yaml", 12, "tree.sequence.children[1].with.speed"),
        ("many_errors.yaml", 13, "tree.sequence.children[2].retry"),
        ("many_errors.yaml", 14, "tree.sequence.children[3].parallel"),
        ("many_errors.yaml", 16, "tree.sequence.children[4].include"),
        ("many_errors.yaml", 18, "tree.sequence.children[5].with.width"),
    ]


def test_missing_and_empty_files(tmp_path):
    (tmp_path / "empty.yaml").write_text("")
    (tmp_path / "list.yaml").write_text("- a\n- b\n")
    (tmp_path / "bare.yaml").write_text("description: no name, no tree\n")
    with pytest.raises(RecipeError) as info:
        load_recipe(tmp_path / "nope.yaml")
    assert info.value.errors == [f"{tmp_path / 'nope.yaml'}: recipe file not found"]
    assert "the file is empty" in errors_of(str(tmp_path / "empty.yaml"))[0][3]
    assert "a recipe is a mapping" in errors_of(str(tmp_path / "list.yaml"))[0][3]
    keys = [key for _, _, key, _ in errors_of(str(tmp_path / "bare.yaml"))]
    assert "name" in keys and "tree" in keys


# --- a valid recipe ---------------------------------------------------------------------------

def test_valid_recipe_with_include_and_params():
    r = load_recipe("valid.yaml")
    assert r.name == "valid-demo"
    assert r.trials == 3
    assert r.cell == "cells/test.yaml"
    assert r.cell_path == (DATA / "cells" / "test.yaml").resolve()
    assert r.path == (DATA / "valid.yaml").resolve()
    assert r.includes == [(DATA / "subtrees" / "approach.yaml").resolve()]
    assert r.params == {"home": "home", "speed": 0.5, "tries": 2, "offsets": [0.0, 0.001, 0.002]}

    root = r.tree
    assert isinstance(root, CompositeSpec) and root.kind == "sequence" and root.name == "demo"
    go_home, retry, approach, recover, par = root.children
    # $params substituted with their YAML types, validated into the skill's Params instance
    assert isinstance(go_home, SkillSpec) and go_home.name == "go home"
    assert isinstance(go_home.params, _TestMove.Params)
    assert go_home.params.pose == "home" and go_home.params.speed == 0.5
    assert isinstance(retry, DecoratorSpec) and retry.attempts == 2
    assert retry.child.params.offsets == [0.0, 0.001, 0.002]
    # the include is inlined; its `with:` overrides the sub-tree's defaults; the include's name wins
    assert isinstance(approach, CompositeSpec) and approach.name == "approach twice"
    rep, grip = approach.children
    assert rep.kind == "repeat" and rep.count == 2
    assert rep.child.kind == "timeout" and rep.child.seconds == 5.0
    assert rep.child.child.params.pose == "home"  # target: $home
    assert grip.params.width == 0.02
    assert approach.children[0].source.startswith("subtrees/approach.yaml:")
    # $$ escapes a literal dollar
    assert recover.memory is False and recover.children[1].params.pose == "$literal"
    assert recover.children[0].kind == "inverter"
    # selected by child name → index
    assert par.policy == "success_on_selected" and par.selected == [0]


def test_overrides_replace_params_and_are_validated_where_used():
    r = load_recipe("valid.yaml", overrides={"speed": 0.1, "tries": 4})
    assert r.params["speed"] == 0.1 and r.overrides == {"speed": 0.1, "tries": 4}
    assert r.tree.children[0].params.speed == 0.1
    assert r.tree.children[1].attempts == 4

    errs = errors_of("valid.yaml", overrides={"speed": "fast", "tries": 0, "colour": 1})
    assert where(errs) == [
        ("valid.yaml", 5, "params.colour"),
        ("valid.yaml", 16, "tree.sequence.children[0].with.speed"),
        ("valid.yaml", 18, "tree.sequence.children[1].retry.attempts"),
    ]
    assert "no such parameter" in errs[0][3]
    assert "(value of $speed)" in errs[1][3]


def test_parse_param_overrides():
    assert parse_param_overrides(["a=0.02", "b=true", "c=[1, 2]", "d=text"]) == \
        {"a": 0.02, "b": True, "c": [1, 2], "d": "text"}
    with pytest.raises(RecipeError) as info:
        parse_param_overrides(["nonsense", "x=[1"])
    assert len(info.value.errors) == 2 and info.value.errors[0].startswith("--param 'nonsense'")


def test_content_hash_covers_included_files(tmp_path):
    shutil.copytree(DATA, tmp_path / "r")
    recipe = tmp_path / "r" / "valid.yaml"
    h1 = load_recipe(recipe).content_hash
    assert load_recipe(recipe).content_hash == h1  # deterministic
    sub = tmp_path / "r" / "subtrees" / "approach.yaml"
    sub.write_text(sub.read_text().replace("count: 2", "count: 3"))
    r2 = load_recipe(recipe)
    assert r2.tree.children[2].children[0].count == 3
    assert r2.content_hash != h1
    recipe.write_text(recipe.read_text() + "\n# a comment changes the bytes\n")
    assert load_recipe(recipe).content_hash not in (h1, r2.content_hash)


# --- cell check ----------------------------------------------------------------------------------

def test_cell_check_ok_and_errors_exit_1_without_traceback():
    runner = CliRunner()
    ok = runner.invoke(cli, ["check", "valid.yaml"])
    assert ok.exit_code == 0, ok.output
    assert ok.output == "ok: valid.yaml\n"

    bad = runner.invoke(cli, ["check", "valid.yaml", "unknown_skill.yaml", "many_errors.yaml"])
    assert bad.exit_code == 1
    lines = bad.output.splitlines()
    assert lines[0] == "ok: valid.yaml"
    assert lines[1].startswith("unknown_skill.yaml:6: tree.sequence.children[0].skill: unknown skill")
    assert len([x for x in lines if x.startswith("many_errors.yaml:")]) == 8
    assert "Traceback" not in bad.output


def test_cell_check_every_fixture_fails_with_file_line_errors():
    runner = CliRunner()
    bad = sorted(p.name for p in DATA.glob("*.yaml") if p.name != "valid.yaml")
    assert len(bad) >= 14
    for name in bad:
        res = runner.invoke(cli, ["check", name])
        assert res.exit_code == 1, name
        assert res.output and all(line.startswith(f"{name}:") or line.startswith("subtrees/")
                                  for line in res.output.splitlines()), res.output
        assert "Traceback" not in res.output


def test_cell_check_param_override():
    runner = CliRunner()
    res = runner.invoke(cli, ["check", "valid.yaml", "-p", "speed=fast"])
    assert res.exit_code == 1
    assert res.output.startswith("valid.yaml:16: tree.sequence.children[0].with.speed:")
    res = runner.invoke(cli, ["check", "valid.yaml", "--param", "speed=0.3"])
    assert res.exit_code == 0 and res.output == "ok: valid.yaml\n"


def test_errors_inside_a_subtree_name_the_include_and_the_param(tmp_path):
    (tmp_path / "cell.yaml").write_text("name: t\nrobot: {type: sim}\ngripper: {type: sim}\n")
    (tmp_path / "sub.yaml").write_text("params: {target: home}\ntree:\n  skill: _test_move\n"
                                       "  with: {pose: $target, speed: $fast}\n")
    (tmp_path / "main.yaml").write_text("name: m\ncell: cell.yaml\ntree:\n  include: sub.yaml\n"
                                        "  with: {target: 3}\n")
    errs = errors_of(str(tmp_path / "main.yaml"))
    sub = str(tmp_path / "sub.yaml")
    assert sorted(where(errs)) == [(sub, 4, "tree.with.pose"), (sub, 4, "tree.with.speed")]
    by_key = {key: msg for _, _, key, msg in errs}
    assert "valid string" in by_key["tree.with.pose"] and "(value of $target)" in by_key["tree.with.pose"]
    assert by_key["tree.with.pose"].endswith(f"(included from {tmp_path / 'main.yaml'}:4)")
    assert "undefined parameter $fast" in by_key["tree.with.speed"]
    assert "defined here: target" in by_key["tree.with.speed"]


def test_recursive_yaml_alias_is_an_error_not_a_crash(tmp_path):
    (tmp_path / "cell.yaml").write_text("name: t\nrobot: {type: sim}\ngripper: {type: sim}\n")
    path = tmp_path / "loop.yaml"
    path.write_text("name: loop\ncell: cell.yaml\ntree: &a\n  sequence: {children: [*a]}\n")
    errs = errors_of(str(path))
    assert errs[0][2] == "tree.sequence.children[0]" and "alias" in errs[0][3]


def test_every_shipped_recipe_checks_ok(monkeypatch):
    root = DATA.parents[2] / "recipes"
    shipped = sorted(root.glob("*.yaml"))
    assert root / "smoke.yaml" in shipped
    monkeypatch.chdir(root.parent)
    res = CliRunner().invoke(cli, ["check", *[str(p.relative_to(root.parent)) for p in shipped]])
    assert res.exit_code == 0, res.output
    assert res.output.splitlines() == [f"ok: recipes/{p.name}" for p in shipped]
