"""cell.runtime: the process-wide allocator settings that `cell` applies at start-up."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from cell.runtime import keep_arrays_on_heap

ROOT = Path(__file__).resolve().parents[1]
PRELUDES = {
    "plain": "",
    "tuned": "from cell.runtime import keep_arrays_on_heap\nassert keep_arrays_on_heap()",
    # any command: the group's callback runs before it
    "cell command": "from cell.cli import main\nmain(['skills', '--json'], standalone_mode=False)",
}
# Page faults while image-sized float arrays are made and dropped, in a fresh process (the setting is
# process-wide: this test's own process may have it already).
FAULTS = textwrap.dedent("""
    import resource
    import numpy as np
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(50):
        b = np.ones((480, 640), np.float32)
        c = b * 2
        del b, c
    print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
""")


def _faults(prelude: str) -> int:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    out = subprocess.run([sys.executable, "-c", PRELUDES[prelude] + "\n" + FAULTS], cwd=ROOT, env=clean,
                         capture_output=True, text=True, check=True).stdout
    return int(out.split()[-1])


def test_image_sized_arrays_stop_faulting_once_kept_on_the_heap_and_the_cell_command_does_so():
    # (glibc's behaviour: the project runs on Debian, README; off glibc nothing is set, the test below)
    plain = _faults("plain")
    assert plain > 5000  # 50 × two 1.2 MB arrays, each served from fresh pages
    assert _faults("tuned") < plain / 10
    assert _faults("cell command") < plain / 10


def test_a_setting_from_the_environment_wins(monkeypatch):
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "131072")
    assert keep_arrays_on_heap() is False


def test_off_linux_nothing_is_set(monkeypatch):
    monkeypatch.setattr(sys, "platform", "darwin")
    assert keep_arrays_on_heap() is False
