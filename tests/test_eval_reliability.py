"""Evaluation runs lose no work and leave no process behind: a killed or terminated run's
workers exit with it and the run resumes; an agent that raises on one seed costs only that
seed; episode files that cannot be used are set aside and their episodes run again; files
are written with the permissions a plain ``open`` gives."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from tests.failing_agent import FAIL_SEED_ENV, SEED_LOG_ENV
from tfp_bench.harness.evaluation import EpisodeError, EpisodeFileWarning, EvalConfig, evaluate, load_records
from tfp_bench.harness.session import Session
from tfp_bench.core.io import write_json_atomic, write_text_atomic
from tfp_bench.core.seeds import test_seeds as eval_seeds
from tfp_bench.harness.run_folder import locked
from tfp_bench.harness.workers import Terminated, sigterm_raises

ENV = "TFP/ObjectSwap-v0"
MARK = "TFP_TEST_PROCESS_MARK"  # put in a test run's environment, so its processes can be found
FAILING = "tests.failing_agent:FailOnSeed"


# ------------------------------------------------------------------ helpers
def _marked(marker: str) -> dict[int, str]:
    """Live processes (pid -> command line) whose environment holds ``MARK=marker``."""
    found = {}
    needle = f"{MARK}={marker}".encode()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if needle not in (d / "environ").read_bytes().split(b"\0"):
                continue
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # gone meanwhile, or not ours to read
            continue
        if state != "Z":  # a zombie has exited; only its parent has not reaped it yet
            found[int(d.name)] = cmd
    return found


def _kill_marked(marker: str) -> None:
    """Never leave a test's processes behind, even when the test fails."""
    for pid in _marked(marker):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _eval_command(out: Path, episodes: int = 12, workers: int = 2) -> list[str]:
    exe = shutil.which("tfp-bench", path=str(Path(sys.executable).parent))
    assert exe, f"no tfp-bench command beside {sys.executable}; install the package (pip install -e .)"
    return [exe, "eval", "--agent", "random", "--env", ENV, "--episodes", str(episodes), "--workers",
            str(workers), "--out", str(out)]


def _episode_files(out: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in (out / "episodes").glob("*.json")}


def _valid_record(seed: int) -> dict:
    return {"seed": seed, "success": False, "steps": 450, "queries": 60, "dt_mean": 0.15, "dt_std": 0.0,
            "dt_cv": 0.0, "failure_tag": "Stage"}


# ------------------------------------------------------------------ 1. no orphans
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_a_killed_run_leaves_no_process_behind_and_resumes(sig, tmp_path):
    out, marker = tmp_path / "run", uuid.uuid4().hex
    env = {**os.environ, MARK: marker}
    log_path = tmp_path / "eval.log"
    try:
        with open(log_path, "w") as log:  # a file, not a pipe: a survivor holding a pipe would hang the test
            proc = subprocess.Popen(_eval_command(out), env=env, stdout=log, stderr=subprocess.STDOUT,
                                    start_new_session=True)
        deadline = time.time() + 240
        while len(_episode_files(out) if (out / "episodes").is_dir() else {}) < 2:
            assert proc.poll() is None, f"the run ended before the kill:\n{log_path.read_text()[-3000:]}"
            assert time.time() < deadline, "no episode written in 240 s"
            time.sleep(0.05)
        children = set(_marked(marker)) - {proc.pid}
        assert len(children) >= 3, f"expected 2 workers and the resource tracker, found {_marked(marker)}"
        os.kill(proc.pid, sig)
        rc = proc.wait(timeout=60)
        deadline = time.time() + 10
        while _marked(marker) and time.time() < deadline:
            time.sleep(0.1)
        assert _marked(marker) == {}, "processes outlived the killed run"
        if sig == signal.SIGTERM:  # stopped like Ctrl-C: a normal nonzero exit, no traceback
            text = log_path.read_text()
            assert rc > 0, f"exit status {rc} (negative: died of the signal)\n{text[-3000:]}"
            assert "Traceback" not in text, text[-3000:]
    finally:
        _kill_marked(marker)
    kept = _episode_files(out)
    assert 2 <= len(kept) < 12, "the kill should land mid-run"
    assert not (out / "results.json").exists()

    try:
        with open(log_path, "w") as log:
            rc = subprocess.run(_eval_command(out), env=env, stdout=log, stderr=subprocess.STDOUT, timeout=600,
                                check=False).returncode
    finally:
        _kill_marked(marker)
    assert rc == 0, log_path.read_text()[-3000:]
    assert sorted(load_records(out)) == sorted(eval_seeds(12))
    assert {k: v for k, v in _episode_files(out).items() if k in kept} == kept, "finished episodes were re-run"
    doc = json.loads((out / "results.json").read_text())
    assert len({e["seed"] for e in doc["episodes"]}) == 12
    assert not list(out.rglob("*.tmp"))


def test_the_parent_watchdog_alone_ends_an_orphan(tmp_path):
    """The portable fallback: without the Linux death signal, polling the parent pid ends
    a worker whose parent was killed."""
    marker = uuid.uuid4().hex
    child = "import sys; from tfp_bench.harness.workers import _watch_parent; _watch_parent(int(sys.argv[1]), 0.1)"
    parent = ("import os, subprocess, sys, time; "
              f"p = subprocess.Popen([sys.executable, '-c', {child!r}, str(os.getpid())]); print(p.pid, flush=True); "
              "time.sleep(120)")
    try:
        proc = subprocess.Popen([sys.executable, "-c", parent], env={**os.environ, MARK: marker},
                                stdout=subprocess.PIPE, text=True, start_new_session=True)
        worker = int(proc.stdout.readline())
        assert worker in _marked(marker)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.time() + 10
        while worker in _marked(marker) and time.time() < deadline:
            time.sleep(0.05)
        assert worker not in _marked(marker), "the orphan kept running"
    finally:
        _kill_marked(marker)


def test_sigterm_raises_only_within_the_block_and_an_ignored_sigterm_stays_ignored():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated, match="stopped by SIGTERM"), sigterm_raises():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # interrupted at once
    assert signal.getsignal(signal.SIGTERM) is before
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        with sigterm_raises():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.2)
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, before)
    assert issubclass(Terminated, KeyboardInterrupt)  # unwinds, and is reported, like Ctrl-C


# ------------------------------------------------------------------ 2. an agent that raises
@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_an_agent_that_raises_on_one_seed_costs_only_that_seed(workers, tmp_path, monkeypatch):
    seeds = eval_seeds(12)
    bad = seeds[4]  # FailOnSeed's default
    log = tmp_path / "seeds.log"
    monkeypatch.delenv(FAIL_SEED_ENV, raising=False)
    monkeypatch.setenv(SEED_LOG_ENV, str(log))
    out = tmp_path / "run"
    cfg = EvalConfig(env_id=ENV, agent=FAILING, episodes=12, workers=workers)
    ran: list[int] = []
    with pytest.raises(EpisodeError) as err:
        evaluate(cfg, out, on_episode=lambda r: ran.append(r["seed"]))
    assert isinstance(err.value, ValueError)  # what the CLI prints as a one-line error
    msg = str(err.value)
    assert f"agent {FAILING!r} on {ENV} failed on seed {bad} (RuntimeError: FailOnSeed fails on seed {bad}" in msg
    assert "failing_agent.py" in msg and "11 of the 12 episodes are written" in msg, msg
    assert [f.seed for f in err.value.failures] == [bad] and "Traceback" in err.value.failures[0].traceback
    assert sorted(ran) == sorted(load_records(out)) == sorted(set(seeds) - {bad})
    assert not (out / "results.json").exists()

    # the same evaluation again runs only the missing seed (and fails on it again)
    log.write_text("")
    with pytest.raises(EpisodeError, match=f"failed on seed {bad} "):
        evaluate(cfg, out)
    assert log.read_text().split() == [str(bad)]
    # fixed: it runs that seed alone and completes
    monkeypatch.setenv(FAIL_SEED_ENV, "none")
    ran.clear()
    doc = evaluate(cfg, out, on_episode=lambda r: ran.append(r["seed"]))
    assert ran == [bad] and doc["seeds"] == seeds and doc["summary"]["episodes"] == 12
    # episodes after the failure are what they are in a run without one (FailOnSeed acts as random)
    s = Session.build(ENV, "state", "random", cfg.executor)
    by_seed = {e["seed"]: e for e in doc["episodes"]}
    for seed in seeds[5:7]:
        assert s.run_episode(seed)[0] == by_seed[seed]
    s.close()


def test_the_cli_names_the_failing_seed_in_one_error_line(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from tfp_bench.cli import app

    bad = eval_seeds(2)[1]
    monkeypatch.setenv(FAIL_SEED_ENV, str(bad))
    r = CliRunner().invoke(app, ["eval", "--agent", FAILING, "--env", ENV, "--episodes", "2", "--workers", "1",
                                 "--out", str(tmp_path / "run")])
    text = " ".join(r.output.split())  # the console wraps long lines
    assert r.exit_code == 2, r.output
    assert f"error: agent {FAILING!r} on {ENV} failed on seed {bad} (RuntimeError" in text, r.output
    assert "Traceback" not in r.output
    assert sorted(load_records(tmp_path / "run")) == [eval_seeds(2)[0]]


# ------------------------------------------------------------------ 3. unusable episode files
def test_unusable_episode_files_are_set_aside_with_a_warning(tmp_path):
    ep = tmp_path / "episodes"
    ep.mkdir()
    good = _valid_record(7)
    write_json_atomic(ep / "7.json", good)
    bad = {
        "1.json": b'{"seed": 1, "note": "\xff"}',  # not UTF-8
        "2.json": json.dumps({**_valid_record(2), "seed": "abc"}).encode(),
        "3.json": json.dumps({**_valid_record(3), "seed": None}).encode(),
        "4.json": b'"an episode"',
        "5.json": b"[5, true]",
        "8.json": json.dumps(_valid_record(9)).encode(),  # seed and file name disagree
        "10.json": json.dumps({"seed": 10, "success": True}).encode(),
        "11.json": json.dumps({**_valid_record(11), "steps": "many"}).encode(),
        "12.json": b"{half a rec",
    }
    for name, data in bad.items():
        (ep / name).write_bytes(data)
    (ep / "6.json").mkdir()  # a directory named like an episode file
    (ep / "1.json.bad").write_text("set aside by an earlier run")
    with pytest.warns(EpisodeFileWarning) as caught:
        records = load_records(tmp_path)
    assert records == {7: good}
    messages = [str(w.message) for w in caught]
    for name in [*bad, "6.json"]:
        assert any(f"episode file {ep / name} cannot be used" in m for m in messages), (name, messages)
        assert not (ep / name).exists()
    assert (ep / "1.json.bad2").read_bytes() == bad["1.json"] and (ep / "6.json.bad").is_dir()
    text = "\n".join(messages)
    for expected in ("not UTF-8 text", "field 'seed' is \"abc\", expected an integer",
                     "field 'seed' is null, expected an integer", "holds a string, expected an object",
                     "holds an array, expected an object", "not a regular file",
                     "it holds seed 9, which belongs in 9.json", "missing field(s) steps, queries",
                     "field 'steps' is \"many\", expected an integer", "not JSON"):
        assert expected in text, (expected, text)
    assert load_records(tmp_path) == {7: good}  # nothing left to warn about


@pytest.mark.slow
def test_a_resumed_run_reruns_set_aside_episodes_and_clears_partial_writes(tmp_path):
    out = tmp_path / "run"
    cfg = EvalConfig(env_id=ENV, agent="random", episodes=3)
    first = evaluate(cfg, out)
    seeds = eval_seeds(3)
    (out / "episodes" / f"{seeds[0]}.json").write_bytes(b"\x80\x81")
    (out / "episodes" / f"{seeds[2]}.json").write_text(json.dumps({"seed": seeds[2]}))
    (out / "results.json").unlink()
    strays = [out / "episodes" / f".{seeds[1]}.json.0a1b2c3d.tmp", out / ".results.json.0a1b2c3d.tmp"]
    for p in strays:
        p.write_text('{"half')
    ran: list[int] = []
    with pytest.warns(EpisodeFileWarning):
        again = evaluate(cfg, out, on_episode=lambda r: ran.append(r["seed"]))
    assert sorted(ran) == [seeds[0], seeds[2]]
    assert not any(p.exists() for p in strays)
    assert {k: v for k, v in again.items() if k != "created"} == {k: v for k, v in first.items() if k != "created"}


def test_a_folder_another_evaluation_is_using_is_refused(tmp_path):
    out = tmp_path / "run"
    expected = (f"run folder {out} is in use by another evaluation (process {os.getpid()}); wait for it to end, "
                "or evaluate into another --out")
    with locked(out), pytest.raises(ValueError, match=re.escape(expected)):
        evaluate(EvalConfig(env_id=ENV, agent="random", episodes=1), out)
    assert not (out / "episodes").exists()


# ------------------------------------------------------------------ 4. permissions
@pytest.fixture
def umask():
    """Set the process umask for a test; the earlier one comes back after."""
    old = os.umask(0o022)
    os.umask(old)
    yield os.umask
    os.umask(old)


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o077, 0o002], ids=lambda m: f"umask{m:03o}")
def test_atomic_writes_get_the_permissions_of_open(mask, tmp_path, umask):
    umask(mask)
    with open(tmp_path / "plain.txt", "w") as f:
        f.write("x")
    write_text_atomic(tmp_path / "new.txt", "x")
    (tmp_path / "old.json").write_text("{}")
    os.chmod(tmp_path / "old.json", 0o600)
    write_json_atomic(tmp_path / "old.json", {"a": 1})
    assert _mode(tmp_path / "new.txt") == _mode(tmp_path / "old.json") == _mode(tmp_path / "plain.txt") == 0o666 & ~mask
    assert json.loads((tmp_path / "old.json").read_text()) == {"a": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.txt", "old.json", "plain.txt"]  # no temporary left


def test_run_and_leaderboard_files_are_readable_by_others(tmp_path, umask):
    from tfp_bench.board.leaderboard import render

    umask(0o022)
    before = signal.getsignal(signal.SIGTERM)
    evaluate(EvalConfig(env_id=ENV, agent="random", episodes=1), tmp_path / "run")
    assert signal.getsignal(signal.SIGTERM) is before  # evaluate leaves no handler behind
    files = [tmp_path / "run" / "results.json", tmp_path / "run" / "run.json",
             *(tmp_path / "run" / "episodes").glob("*.json"), *render(tmp_path / "lb")]
    assert len(files) == 5
    assert {p.name: oct(_mode(p)) for p in files} == {p.name: oct(0o644) for p in files}
