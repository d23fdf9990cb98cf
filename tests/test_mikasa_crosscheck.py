"""TFP/ShellGameTouch-v0 against MIKASA-Robo's original (benchmarks/mikasa_crosscheck.py;
the original's YCB mug is replaced by one generated in code).

``scripts/setup.sh`` installs ``mikasa-robo-suite`` with the maniskill extra. Skipped with
a reason where it, mani-skill or a Vulkan device is missing, unless
TFP_REQUIRE_SIMULATORS=1 (set by .ci/run), which turns the skip into a failure.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tfp_bench.envs.shell_game.expert import ShellGameExpertConfig

ROOT = Path(__file__).resolve().parents[1]
EPISODES = 5
BRANCH_STEP = ShellGameExpertConfig().branch_step
INSTALL = "pip install --no-deps mikasa-robo-suite==1.0.0"


def _crosscheck_ready() -> tuple[bool, str]:
    if importlib.util.find_spec("mani_skill") is None:
        return False, "mani-skill not installed (pip install -e '.[maniskill]')"
    if importlib.util.find_spec("mikasa_robo_suite") is None:
        return False, f"mikasa-robo-suite not installed ({INSTALL}; scripts/setup.sh does it with the maniskill extra)"
    from tfp_bench.envs.shell_game.vulkan import vulkan_device
    return vulkan_device()


_READY, _WHY = _crosscheck_ready()
if not _READY:
    if os.environ.get("TFP_REQUIRE_SIMULATORS") == "1":
        raise RuntimeError(f"TFP_REQUIRE_SIMULATORS=1 but the MIKASA cross-check cannot run here: {_WHY}")
    pytest.skip(f"MIKASA cross-check unavailable: {_WHY}", allow_module_level=True)

pytestmark = pytest.mark.slow   # whole episodes on both simulators


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("mikasa") / "cross.json"
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "mikasa_crosscheck.py"),
                           "--episodes", str(EPISODES), "--json", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text())


def test_same_expert_same_success_and_cue_timing(result):
    ours, orig = result["tfp"], result["mikasa"]
    # the expert plans with each env's own control interval: both run at 20 Hz
    assert ours["control_dt"] == pytest.approx(0.05) and orig["control_dt"] == pytest.approx(0.05)
    assert ours["episodes"] == orig["episodes"] == EPISODES
    assert ours["successes"] == orig["successes"] == EPISODES
    for rows in result["rows"]:
        assert [r["seed"] for r in rows] == list(range(EPISODES))
        for r in rows:
            assert r["success"], r
            # the expert heads for the answer only from BRANCH_STEP on: success comes from its touch
            assert BRANCH_STEP < r["success_step"] <= 90, r
    assert ours["mugs_down_steps"] == orig["mugs_down_steps"] == [5]


def test_mug_height_and_drift(result):
    ours, orig = result["tfp"], result["mikasa"]
    assert ours["mug_height_at_step_10"] == pytest.approx(0.04, abs=2e-3)
    assert abs(ours["mug_height_at_step_10"] - orig["mug_height_at_step_10"]) < 5e-3
    # kinematic mugs stay where they were put (up to float round-off: 5e-10 m seen on 20 seeds)
    assert ours["max_mug_drift_at_step_10"] < 1e-6
    # the original's dynamic mugs slide after coming back down (about 8 cm by step 10)
    assert 0.03 < orig["max_mug_drift_at_step_10"] < 0.15
    assert all(r["mug_drift"] < 1e-6 for r in result["rows"][0])
    assert all(r["mug_drift"] > 0.01 for r in result["rows"][1])
