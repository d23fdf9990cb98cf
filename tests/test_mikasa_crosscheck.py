"""Optional: TFP/ShellGameTouch-v0 against MIKASA-Robo's original, where
``mikasa-robo-suite`` is installed (``pip install --no-deps mikasa-robo-suite==1.0.0``).
The original's YCB mug is replaced by one generated in code (benchmarks/mikasa_crosscheck.py)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(importlib.util.find_spec("mikasa_robo_suite") is None,
                       reason="mikasa-robo-suite not installed (optional: pip install --no-deps mikasa-robo-suite==1.0.0)"),
]


def test_same_expert_same_success_and_cue_timing(tmp_path):
    out = tmp_path / "cross.json"
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "mikasa_crosscheck.py"), "--episodes", "5",
                           "--json", str(out)], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(out.read_text())
    ours, orig = res["tfp"], res["mikasa"]
    assert ours["successes"] == orig["successes"] == 5
    assert ours["mugs_down_steps"] == orig["mugs_down_steps"] == [5]
    assert abs(ours["mug_height_at_step_10"] - orig["mug_height_at_step_10"]) < 5e-3
    assert ours["max_mug_drift_at_step_10"] == 0.0      # kinematic mugs stay where they were put
