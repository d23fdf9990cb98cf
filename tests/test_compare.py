"""The comparison table against a baseline agent."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tfp_bench.board.compare import comparison_table, load_results, pooled_table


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
    from tfp_bench.core.stats import mcnemar_exact, paired_difference_interval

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


def _seeded(agent, successes, seed, schedule="jitter"):
    d = _doc(agent, successes, schedule=schedule)
    d["agent"]["config"] = {"train": {"steps": 10000, "seed": seed}}
    return d


def test_pooled_rows_sum_training_seeds_and_say_when_intervals_are_apart():
    docs = [_seeded("tfp", 70, 1), _seeded("tfp", 60, 0), _seeded("tfp", 80, 2),
            _seeded("tfp-no-dt", 40, 0), _seeded("tfp-no-dt", 50, 1), _seeded("tfp-no-dt", 45, 2),
            _seeded("gru", 52, 0), _seeded("tfp", 30, 0, schedule="full"), _seeded("tfp-no-dt", 31, 0, schedule="full")]
    table = pooled_table(docs, baseline="tfp-no-dt").splitlines()
    # 210/300 against 135/300: Wilson [64.6, 74.9] above [39.5, 50.7]; seeds listed in order
    assert table[2] == "| tfp | jitter | 0, 1, 2 | 60, 70, 80 | 210/300 | [64.6, 74.9] | +25.0 [+17.3, +32.7] | above |"
    assert table[3].startswith("| tfp-no-dt | jitter | 0, 1, 2 | 40, 50, 45 | 135/300 | [39.5, 50.7] | - | - |")
    assert table[4].endswith("| 52/100 | [42.3, 61.5] | +7.0 [-4.3, +18.3] | overlap |")
    assert table[5].endswith("| 30/100 | [21.9, 39.6] | -1.0 [-13.8, +11.8] | overlap |")  # its own schedule's baseline
    assert pooled_table([_doc("oracle", 99), _doc("reactive", 40)]).splitlines()[2].startswith(
        "| oracle | adaptive | - | 99 | 99/100 | [94.6, 99.8] | +59.0 ")


def test_pooled_rows_refuse_a_repeated_training_seed():
    with pytest.raises(ValueError, match="'tfp' under 'jitter': several results files with training seed 1"):
        pooled_table([_seeded("tfp", 70, 1), _seeded("tfp", 71, 1)])
    with pytest.raises(ValueError, match="different envs"):
        pooled_table([_doc("tfp", 9), _doc("reactive", 4, env="TFP/ObjectSwap-v0")])


def test_several_baseline_seeds_pair_each_file_with_its_own_seed():
    tfp0, tfp1 = _seeded("tfp", 60, 0), _seeded("tfp", 70, 1)
    base0, base1 = _seeded("tfp-no-dt", 40, 0), _seeded("tfp-no-dt", 50, 1)
    table = comparison_table([tfp0, tfp1, _seeded("tfp", 80, 2), base0, base1, _doc("oracle", 99, schedule="jitter")],
                             baseline="tfp-no-dt").splitlines()
    assert "| tfp | jitter | 60/100 | [50.2, 69.1] | +20.0 " in table[2] and "| 20/0, p=" in table[2]
    assert "| tfp | jitter | 70/100 | [60.4, 78.1] | +20.0 " in table[3]
    assert "| tfp | jitter | 80/100 | [71.1, 86.7] | - | - |" in table[4]  # no baseline of seed 2
    assert "| oracle | jitter | 99/100 | [94.6, 99.8] | - | - |" in table[7]  # two baselines, no seed to match
    assert "| tfp-no-dt | jitter | 50/100 | [40.4, 59.6] | - | - |" in table[6]  # a baseline is not compared with itself
    with pytest.raises(ValueError, match="under schedule 'jitter' with training seed 1; pass one per schedule"):
        comparison_table([tfp0, base1, _seeded("tfp-no-dt", 51, 1)], baseline="tfp-no-dt")


def test_rows_name_their_training_seed():
    table = comparison_table([_seeded("tfp", 60, 2), _doc("reactive", 40, schedule="jitter")]).splitlines()
    assert table[0].endswith("| checkpoint sha256 | training seed |")
    assert table[2].endswith("| `abababababab` | 2 |") and table[3].endswith("| `abababababab` | - |")
