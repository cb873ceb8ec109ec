"""`cell tui`: options reach the app; a bad --db or --recipes is one line, exit 1, never a traceback."""

from __future__ import annotations

from click.testing import CliRunner

from cell.cli import cli
from cell.ui.app import CellApp


def test_tui_passes_its_options_to_the_app(tmp_path, monkeypatch):
    seen = {}

    def fake_run(self, *args, **kwargs):
        seen.update(db=self.reader.path, store=self.store.path, recipes=self.recipes_dir,
                    realtime=self.realtime_default)

    monkeypatch.setattr(CellApp, "run", fake_run)
    (tmp_path / "recipes").mkdir()
    result = CliRunner().invoke(cli, ["tui", "--db", str(tmp_path / "log.db"), "--recipes",
                                      str(tmp_path / "recipes"), "--no-realtime"])
    assert result.exit_code == 0, result.output
    assert seen == {"db": tmp_path / "log.db", "store": tmp_path / "log.db", "recipes": tmp_path / "recipes",
                    "realtime": False}


def test_tui_bad_paths_are_one_line_errors(tmp_path):
    result = CliRunner().invoke(cli, ["tui", "--recipes", str(tmp_path / "nowhere")])
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert result.output.strip().splitlines() == [f"error: {tmp_path / 'nowhere'}: no such recipes folder; use --recipes DIR"]
    (tmp_path / "not.db").write_text("this is not sqlite " * 100)
    (tmp_path / "recipes").mkdir()
    result = CliRunner().invoke(cli, ["tui", "--db", str(tmp_path / "not.db"), "--recipes", str(tmp_path / "recipes")])
    assert result.exit_code == 1 and len(result.output.strip().splitlines()) == 1
    assert "not.db" in result.output and "cannot open the run log" in result.output
