"""Sweeps: spec checks, the plan of a learned sweep, tiny sweeps of scripted agents run
for real on local processes and on a local Ray, resuming, a failing job, and that the
committed sweep specs parse and each names a table committed to leaderboards/."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tfp_bench.cli import app
from tfp_bench.pipeline.sweep import load_spec, merged_tables, parse_spec, plan, run_sweep

ENV = "TFP/OccludedIntercept-v0"
REPO = Path(__file__).resolve().parents[1]


def _spec(**kw):
    return parse_spec({"agents": ["oracle", "random"], "envs": [ENV], "episodes": 3, **kw})


@pytest.mark.parametrize(("doc", "message"), [
    ({"envs": [ENV]}, "missing 'agents'"),
    ({"agents": ["tfp"], "envs": [ENV], "colour": 1}, r"unknown keys \['colour'\]"),
    ({"agents": "tfp", "envs": [ENV]}, "agents must be a list of str"),
    ({"agents": ["nope"], "envs": [ENV]}, "unknown agent 'nope'"),
    ({"agents": ["tfp"], "envs": ["TFP/Nope-v0"]}, "unknown env id"),
    ({"agents": ["tfp"], "envs": [ENV], "schedules": ["sometimes"]}, "unknown schedule 'sometimes'"),
    ({"agents": ["tfp"], "envs": [ENV], "budget": "huge"}, "unknown budget 'huge'"),
    ({"agents": ["tfp"], "envs": [ENV], "episodes": True}, "episodes must be int"),
    ({"agents": ["tfp"], "envs": [ENV], "perturbations": ["wind:2"]}, "wind"),
    ({"agents": [], "envs": [ENV]}, "agents is empty"),
    ({"agents": ["tfp"], "envs": [ENV], "episodes": 10**15}, r"episodes must be in \[1, 10000\]"),
    ({"agents": ["tfp"], "envs": [ENV], "workers": 10**6}, r"workers must be in \[1, 64\]"),
    ({"agents": ["tfp"], "envs": [ENV], "noise_scale": float("nan")}, "noise_scale must be a finite number"),
    ({"agents": ["tfp"], "envs": [ENV], "noise_scale": float("inf")}, "noise_scale must be a finite number"),
    ({"agents": ["tfp"], "envs": [ENV], "noise_scale": -1.0}, "noise_scale must be a finite number >= 0"),
    ({"agents": ["tfp"], "envs": [ENV], "train_seeds": [-1]}, r"train_seeds must be in \[0, 2147483647\]"),
    ({"agents": ["tfp"], "envs": [ENV], "train_seeds": [2**63 - 1]}, "train_seeds must be in"),
    ({"agents": ["tfp"], "envs": [ENV], "perturbations": ["layout:2"]}, "does not support the layout perturbation"),
    ({"agents": ["tfp", "tfp"], "envs": [ENV]}, r"agents lists \['tfp'\] more than once"),
    ({"agents": ["tfp"], "envs": [ENV], "train_seeds": list(range(2000))}, "at most 1000"),
])
def test_bad_specs_say_what_is_wrong(doc, message):
    with pytest.raises(ValueError, match=message):
        parse_spec(doc, "s.toml")


def test_a_learned_sweep_plans_collection_then_one_job_per_agent_and_seed(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec = parse_spec({"agents": ["tfp", "reactive", "oracle"], "envs": [ENV], "train_seeds": [0, 1],
                       "schedules": ["full", "random"], "perturbations": ["noise:2"], "budget": "quick",
                       "noise_scale": 0.0})
    collect, jobs = plan(spec)
    assert [j.commands[0][:3] for j in collect] == [("collect", "--env", ENV)]
    assert "mixed" in collect[0].commands[0]  # the task's own demo schedule, where run looks for it
    assert [j.name for j in jobs] == [f"tfp on {ENV}, training seed 0", f"tfp on {ENV}, training seed 1",
                                      f"reactive on {ENV}, training seed 0", f"reactive on {ENV}, training seed 1",
                                      f"oracle on {ENV}"]  # a scripted agent has no training seed
    tfp1 = jobs[1]
    assert len(tfp1.commands) == 4 and len(tfp1.results) == 4  # clean + perturbed, per schedule
    assert ("--train-seed", "1") == tfp1.commands[0][tfp1.commands[0].index("--train-seed"):][:2]
    assert tfp1.commands[1][-2:] == ("--perturb", "noise:2") and "--noise-scale" in tfp1.commands[0]
    assert not any(j.done() for j in jobs)


@pytest.mark.slow
def test_a_local_sweep_runs_resumes_and_merges(tmp_path):
    spec = _spec()
    results, failed = run_sweep(spec, "local", 2, outputs=str(tmp_path), report=lambda m: None)
    assert not failed and len(results) == 2 and all(p.is_file() for p in results)
    table = merged_tables(results, "random")
    assert f"## {ENV} (state track), against random" in table
    assert "| oracle | adaptive | 3/3 |" in table and "| random | adaptive | 0/3 |" in table
    said = []
    again, failed = run_sweep(spec, "local", 2, outputs=str(tmp_path), report=said.append)
    assert said == ["sweep: 2 jobs, 2 already done, 0 to run"] and again == results
    # the jobs wrote their runs (and logs) under the outputs base, not the working directory
    assert (tmp_path / "runs" / "sweep-logs").is_dir() and not failed


@pytest.mark.slow
def test_the_same_sweep_on_a_local_ray_gives_the_same_results(tmp_path):
    try:
        import ray  # noqa: F401
    except ImportError:
        if os.environ.get("TFP_REQUIRE_SIMULATORS") == "1":
            pytest.fail("TFP_REQUIRE_SIMULATORS=1 but ray is not installed (the ray extra)")
        pytest.skip("ray is not installed (pip install -e '.[ray]')")
    local, _ = run_sweep(_spec(), "local", 2, outputs=str(tmp_path / "local"), report=lambda m: None)
    on_ray, failed = run_sweep(_spec(), "ray", 2, outputs=str(tmp_path / "ray"), report=lambda m: None)
    assert not failed and len(on_ray) == 2
    strip = lambda p: {k: v for k, v in json.loads(p.read_text()).items() if k not in ("created", "code")}  # noqa: E731
    assert [strip(p) for p in on_ray] == [strip(p) for p in local]


@pytest.mark.slow
def test_a_failing_job_is_reported_and_the_others_finish(tmp_path, monkeypatch):
    monkeypatch.setenv("TFP_TEST_FAIL_SEED", "1000001")
    monkeypatch.chdir(REPO)  # the failing agent lives in tests/
    spec = parse_spec({"agents": ["tests.failing_agent:FailOnSeed", "oracle"], "envs": [ENV], "episodes": 3},
                      trust_code=True)   # a module from outside the package: the sweep runs it
    results, failed = run_sweep(spec, "local", 2, outputs=str(tmp_path), report=lambda m: None)
    assert failed == [f"tests.failing_agent:FailOnSeed on {ENV}"] and len(results) == 1
    log = next((tmp_path / "runs" / "sweep-logs").glob("tests.failing_agent*"))
    assert "FailOnSeed fails on seed 1000001" in " ".join(log.read_text().split())


@pytest.mark.slow
def test_the_command_and_the_committed_specs(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(f'agents = ["oracle"]\nenvs = ["{ENV}"]\nepisodes = 2\n')
    r = CliRunner().invoke(app, ["--outputs", str(tmp_path), "sweep", str(spec)])
    assert r.exit_code == 0, r.output
    assert "| oracle | adaptive | 2/2 |" in r.output
    r = CliRunner().invoke(app, ["--outputs", str(tmp_path), "sweep", str(spec), "--dry-run"])
    assert r.exit_code == 0 and "(done)" in r.output
    r = CliRunner().invoke(app, ["sweep", str(tmp_path / "none.toml")])
    assert r.exit_code == 2 and "does not exist" in " ".join(r.output.split())
    for path in sorted((REPO / "sweeps").glob("*.toml")):
        assert load_spec(path).agents  # every committed spec parses and names real agents and envs



@pytest.fixture(scope="module")
def committed_jobs() -> set[tuple]:
    """(track, env, agent, schedule, perturbation, training) of every committed entry,
    read once: training is None, and for a learned agent also (steps, training seed,
    noise scale) of its config."""
    from tfp_bench.envs import TRACKS

    folders = [REPO / "leaderboards" / track for track in TRACKS]    # <track>/<env>/[perturbed/]
    out = set()
    for path in [p for f in folders for p in (*f.glob("*/*.json"), *f.glob("*/perturbed/*.json"))]:
        doc = json.loads(path.read_text())
        key = (doc["track"], doc["env"]["id"], doc["agent"]["name"], doc["executor"]["schedule"],
               doc.get("perturbation"))
        out.add(key + (None,))
        config = doc["agent"].get("config") or {}
        if "train" in config:
            out.add(key + ((config["train"]["steps"], config["train"]["seed"], config.get("noise_scale")),))
    return out


@pytest.mark.parametrize("path", sorted((REPO / "sweeps").glob("*.toml")), ids=lambda p: p.stem)
def test_every_committed_spec_names_a_committed_table(path, committed_jobs):
    from tfp_bench.core.budgets import get_budget

    spec = load_spec(path)
    steps = get_budget(spec.budget).steps
    missing = [(a, e, sch, seed, p) for e in spec.envs for a in spec.agents for sch in spec.schedules
               for seed in (spec.train_seeds if spec.is_learned(a) else spec.train_seeds[:1])
               for p in (None, *spec.perturbations)
               if (spec.track, e, a, sch, p, (steps, seed, spec.noise_scale) if spec.is_learned(a) else None)
               not in committed_jobs]
    assert not missing, f"{path.name}: jobs with no committed results file: {missing}"


def test_a_deeply_nested_or_huge_spec_file_is_refused_clearly(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("agents = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(ValueError, match="nested too deeply|cannot be parsed"):
        load_spec(deep)
    huge = tmp_path / "huge.toml"
    huge.write_text("# " + "x" * (2 << 20) + "\n")
    with pytest.raises(ValueError, match="more than a spec's"):
        load_spec(huge)


def test_a_dry_run_of_a_thousand_jobs_plans_in_seconds():
    import time

    spec = parse_spec({"agents": ["tfp", "gru", "reactive", "s4d", "tfp-no-dt"],
                       "envs": ["TFP/ObjectSwap-v2", "TFP/CountingPickPlace-v2", ENV, "TFP/ObjectSwap-v1"],
                       "train_seeds": list(range(50))})
    t0 = time.perf_counter()
    _, jobs = plan(spec)
    assert len(jobs) == 1000 and time.perf_counter() - t0 < 20   # 0.8 s on an idle core; 167 s before


@pytest.mark.mujoco
def test_sigterm_stops_the_whole_sweep_and_says_what_finished(tmp_path):
    """A sweep of three long jobs, one at a time: SIGTERM while the first runs ends it (and
    its evaluation process group), the two queued never start, and the sweep says so."""
    import signal
    import subprocess
    import sys
    import time

    spec = tmp_path / "long.toml"
    spec.write_text(f'agents = ["random", "intercept-memoryless", "intercept-ref"]\nenvs = ["{ENV}"]\n'
                    'episodes = 10000\n')
    proc = subprocess.Popen([sys.executable, "-c", "from tfp_bench.cli import app; app()", "sweep", str(spec),
                             "--jobs", "1"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    logs = tmp_path / "runs" / "sweep-logs"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not any(logs.glob("*.log")):
        time.sleep(0.5)
    time.sleep(3)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=60)
    flat = " ".join(out.split())
    assert proc.returncode == 130, out
    assert "0 job(s) finished, 1 running ended" in flat and "2 never started" in flat, out
    assert len(list(logs.glob("*.log"))) == 1                        # the queued jobs never started
    time.sleep(1)
    left = subprocess.run(["pgrep", "-f", "sweep job"], capture_output=True, text=True).stdout.split()
    assert not left, left
