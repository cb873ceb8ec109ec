"""The insert_wire recipes end to end on the simulated cell, through `cell run` and the run log.

A few fixed-seed trials (batch seed 1: tips bent by about 16°): with the full correction the wire goes in, is secured and passes the
pull test; the same worlds without correction fail at the hole; `cell stats` shows what `cell run` printed.
"""

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from cell.cli import cli
from cell.recipes import load_recipe

ROOT = Path(__file__).resolve().parent.parent
RECIPES = ROOT / "recipes"


def test_the_three_recipes_share_one_subtree_and_differ_in_the_correction():
    seen = {}
    for name in ("insert_wire", "insert_wire_position_only", "insert_wire_no_correction"):
        r = load_recipe(RECIPES / f"{name}.yaml")
        assert [Path(p).name for p in r.includes] == ["insert_wire.yaml"]
        correct = _skill_params(r.tree, "correct_tip")
        seen[name] = (correct.position, correct.orientation)
        assert _skill_params(r.tree, "insert").hole == "terminal_1"
    assert seen == {"insert_wire": (True, True), "insert_wire_position_only": (True, False),
                    "insert_wire_no_correction": (False, False)}


def _skill_params(spec, skill):
    if getattr(spec, "skill", None) == skill:
        return spec.params
    for child in list(getattr(spec, "children", None) or []) + [getattr(spec, "child", None)]:
        if child is not None:
            found = _skill_params(child, skill)
            if found is not None:
                return found
    return None


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return str(tmp_path_factory.mktemp("insert") / "cell.db")


def _run(db, recipe, trials):
    res = CliRunner().invoke(cli, ["run", str(RECIPES / recipe), "--trials", str(trials), "--seed", "1",
                                   "--db", db])
    assert res.exit_code == 0, res.output
    return res.output


def test_full_correction_inserts_secures_and_passes_the_pull_test(db):
    out = _run(db, "insert_wire.yaml", 2)
    assert "successes: 2/2 = 100%" in out
    assert "95% Wilson interval" in out


def test_without_correction_the_same_worlds_fail_at_the_hole(db):
    out = _run(db, "insert_wire_no_correction.yaml", 2)
    assert "successes: 0/2 = 0%" in out
    assert "leading failure causes: insertion_blocked ×2" in out


def test_stats_show_the_same_from_the_log(db):
    res = CliRunner().invoke(cli, ["stats", "--db", db, "--json"])
    assert res.exit_code == 0, res.output
    rows = {r["recipe"]: r for r in json.loads(res.output)}
    assert rows["insert-wire"]["successes"] == 2 and rows["insert-wire"]["runs"] == 2
    assert rows["insert-wire-no-correction"]["successes"] == 0
    res = CliRunner().invoke(cli, ["stats", "--db", db, "--by", "cause", "--json"])
    causes = {(r["recipe"], r["cause"]): r["runs"] for r in json.loads(res.output)}
    assert causes == {("insert-wire-no-correction", "insertion_blocked"): 2}
