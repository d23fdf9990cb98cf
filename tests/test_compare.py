"""The comparison table against a baseline agent."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tfp_bench.compare import comparison_table, load_results


def _doc(agent, successes, n=100, env="TFP/ShellGameTouch-v0", tag="Target", schedule="adaptive"):
    eps = [{"seed": i, "success": i < successes, "failure_tag": None if i < successes else tag, "dt_mean": 0.4,
            "dt_cv": 0.25} for i in range(n)]
    return {"env": {"id": env}, "agent": {"name": agent, "checkpoint_sha256": "ab" * 32},
            "executor": {"schedule": schedule}, "summary": {"successes": successes, "episodes": n}, "episodes": eps}


def test_rows_intervals_and_differences():
    table = comparison_table([_doc("tfp", 92), _doc("reactive", 40)]).splitlines()
    # seeds 0-39 solved by both, 40-91 only by tfp: 52 discordant pairs, all one way
    assert table[2].startswith("| tfp | adaptive | 92/100 | [85.0, 95.9] | +52.0 [+41.0, +63.0] | 52/0, p=4.4e-16 | "
                               "Target 8 | - | 0.400 / 0.25 | `abababababab` |")
    assert table[3].startswith("| reactive | adaptive | 40/100 | [30.9, 49.8] | - | - | Target 60 |")


def test_each_schedule_is_compared_with_its_own_baseline():
    docs = [_doc("tfp", 90, schedule="random"), _doc("reactive", 40, schedule="random"),
            _doc("tfp", 80, schedule="full"), _doc("reactive", 70, schedule="full"), _doc("gru", 50, schedule="jitter")]
    table = comparison_table(docs).splitlines()
    assert "| tfp | random | 90/100 | [82.6, 94.5] | +50.0 " in table[2]
    assert "| tfp | full | 80/100 | [71.1, 86.7] | +10.0 " in table[4]
    assert "| gru | jitter | 50/100 | [40.4, 59.6] | - | - |" in table[6]  # no baseline under jitter
    with pytest.raises(ValueError, match="several results files for the baseline 'reactive' under schedule 'full'"):
        comparison_table(docs + [_doc("reactive", 10, schedule="full")])


def test_mean_final_stage_where_every_record_has_one():
    tfp, reactive = _doc("tfp", 3, n=4), _doc("reactive", 0, n=4)
    for e, st in zip(tfp["episodes"], [2, 2, 1, 0]):
        e["stage"] = st
    for e in reactive["episodes"][:3]:  # one record without a stage: no mean
        e["stage"] = 0
    table = comparison_table([tfp, reactive]).splitlines()
    assert "| Target 1 | 1.25 | 0.400 / 0.25 |" in table[2]
    assert "| Target 4 | - | 0.400 / 0.25 |" in table[3]


def test_paired_column_needs_the_same_seeds():
    other = _doc("gru", 50)
    for e in other["episodes"]:
        e["seed"] += 1000
    assert "| gru | adaptive | 50/100 | [40.4, 59.6] | +10.0 [-3.7, +23.7] | - |" in comparison_table([other, _doc("reactive", 40)])


def test_paired_statistics():
    from tfp_bench.stats import mcnemar_exact, paired_difference_interval

    assert mcnemar_exact(0, 0) == 1.0 and mcnemar_exact(3, 3) == 1.0
    assert abs(mcnemar_exact(10, 2) - 158 / 4096) < 1e-12  # 2 * (C(12,0) + C(12,1) + C(12,2)) / 2^12
    assert mcnemar_exact(2, 10) == mcnemar_exact(10, 2)
    assert paired_difference_interval(10, 2, 100).as_percent() == (8.0, 1.4, 14.6)
    with pytest.raises(ValueError, match="non-negative integer"):
        mcnemar_exact(-1, 2)
    with pytest.raises(ValueError, match="b \\+ c <= n"):
        paired_difference_interval(60, 50, 100)


def test_errors_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="different envs"):
        comparison_table([_doc("tfp", 9), _doc("reactive", 4, env="TFP/ObjectSwap-v0")])
    with pytest.raises(ValueError, match="several results files for the baseline 'reactive' under schedule 'adaptive'"):
        comparison_table([_doc("reactive", 9), _doc("reactive", 4)])
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="bad.json: cannot read a results file"):
        load_results([bad])
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps(_doc("gru", 5)))  # enough for the table, not a results file
    with pytest.raises(ValueError, match="partial.json is not a valid results file: schema: expected"):
        load_results([partial])
    entry = Path(__file__).resolve().parents[1] / "leaderboards/state/TFP_ObjectSwap-v0/random__adaptive__44136fa3.json"
    assert load_results([entry])[0]["agent"]["name"] == "random"
