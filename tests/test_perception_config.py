"""The cell config's `perception.segmenter` is what the perception skills use unless a recipe sets `method`."""

from types import SimpleNamespace

import pytest

from cell.config import load_cell_config
from cell.errors import ConfigError
from skills._dlo import segmenter_for


def _skill(method, segmenter):
    config = SimpleNamespace(perception=SimpleNamespace(segmenter=segmenter))
    return SimpleNamespace(params=SimpleNamespace(method=method), cell=SimpleNamespace(config=config))


def test_skill_method_overrides_the_cell_default():
    assert segmenter_for(_skill(None, "learned")) == "learned"
    assert segmenter_for(_skill("classical", "learned")) == "classical"
    no_param = SimpleNamespace(params=SimpleNamespace(), cell=_skill(None, "learned").cell)
    assert segmenter_for(no_param) == "learned"


def test_sim_cell_defaults_to_the_classical_segmenter():
    assert load_cell_config("sim").perception.segmenter == "classical"


def test_unknown_segmenter_is_one_line_naming_the_key(tmp_path):
    text = (load_cell_config("sim").path.read_text()
            .replace("  segmenter: classical", "  segmenter: deeplab"))
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_cell_config(bad)
    assert f"{bad}: perception.segmenter:" in str(e.value)
    assert len(str(e.value).splitlines()) == 1
