"""The design's import rules and the ground-truth rule, checked on the source."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _imports(path: Path) -> set[str]:
    mods = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            mods |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            mods.add(node.module)
    return mods


def test_perception_and_models_do_not_import_cell_or_skills():
    for pkg in ("perception", "models"):
        for f in (ROOT / pkg).rglob("*.py"):
            bad = {m for m in _imports(f) if m.split(".")[0] in ("cell", "skills")}
            assert not bad, f"{f.relative_to(ROOT)} imports {bad}"


def test_devices_do_not_import_skills_and_sim_only_through_devices_sim():
    for f in (ROOT / "cell").rglob("*.py"):
        rel = f.relative_to(ROOT)
        mods = _imports(f)
        if rel.parts[:2] == ("cell", "devices"):
            assert not {m for m in mods if m.startswith("skills")}, f"{rel} imports skills"
        if rel.parts[:2] != ("cell", "sim") and rel != Path("cell/devices/sim.py"):
            assert not {m for m in mods if m.startswith("cell.sim")}, f"{rel} imports cell.sim directly"


def test_skills_never_read_ground_truth():
    for f in (ROOT / "skills").rglob("*.py"):
        src = f.read_text()
        assert ".truth" not in src, f"{f.relative_to(ROOT)} reads the simulator's ground truth"
        assert not {m for m in _imports(f) if m.startswith("cell.sim")}, f"{f.relative_to(ROOT)} imports cell.sim"
