"""Remote agents: a policy server process (`tfp-bench serve`) serving a built-in learned
agent, queried by evaluation through the remote agent; the same episodes as the agent in
process, and clear errors that lose no finished episode when the server is too slow or
goes away."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from tfp_bench.harness.evaluation import EpisodeError, EvalConfig, evaluate, load_records
from tfp_bench.core.wire import packb, unpackb
from tfp_bench.core.seeds import test_seeds as eval_seeds
from tfp_bench.training.train import TrainConfig, train

ENV = "TFP/ObjectSwap-v1"
TINY = {"d_h": 16, "d_x": 16, "enc_hidden": 16, "dec_width": 16, "dec_blocks": 1}


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    from tfp_bench.training.dataset import collect

    root = tmp_path_factory.mktemp("remote")
    collect(ENV, 2, root / "demos")
    return train(root / "demos", "tfp", root / "tfp.pt", TrainConfig(steps=2, batch_episodes=2, unroll=2),
                 policy_overrides=TINY)


def _serve(*args: str) -> tuple[subprocess.Popen, str]:
    """A `tfp-bench serve` process on a free port, and its address."""
    proc = subprocess.Popen([sys.executable, "-c", "from tfp_bench.cli import app; app()", "serve", *args,
                             "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    line = proc.stdout.readline()
    if not line.startswith("serving"):
        proc.kill()
        raise AssertionError(f"the server did not start: {line}{proc.stderr.read()[-2000:]}")
    return proc, line.split()[-1]


def _stop(proc: subprocess.Popen) -> None:
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


@pytest.mark.slow
def test_a_served_agent_gives_the_episodes_of_the_agent_in_process(checkpoint, tmp_path):
    proc, url = _serve("--agent", "tfp", "--checkpoint", str(checkpoint))
    try:
        here = evaluate(EvalConfig(env_id=ENV, agent="tfp", episodes=2, agent_options={"checkpoint": str(checkpoint)}),
                        tmp_path / "here")
        there = evaluate(EvalConfig(env_id=ENV, agent="remote", episodes=2, workers=2,
                                    agent_options={"remote": url}), tmp_path / "there")
    finally:
        _stop(proc)
    assert there["episodes"] == here["episodes"]  # the executor, dt and seeded sampling unchanged
    served = there["agent"]["config"]["served"]
    assert served["agent"] == "tfp" and served["checkpoint_sha256"] == here["agent"]["checkpoint_sha256"]
    assert served["config"] == here["agent"]["config"]
    assert there["agent"]["weights_sha256"] == here["agent"]["weights_sha256"] is not None


@pytest.mark.slow
def test_a_dropped_server_loses_no_finished_episode(checkpoint, tmp_path):
    proc, url = _serve("--agent", "tfp", "--checkpoint", str(checkpoint))
    out = tmp_path / "run"
    done = threading.Event()

    def kill_after_first():
        while not list((out / "episodes").glob("*.json")):
            time.sleep(0.05)
        _stop(proc)
        done.set()

    killer = threading.Thread(target=kill_after_first, daemon=True)
    killer.start()
    with pytest.raises(EpisodeError) as err:
        evaluate(EvalConfig(env_id=ENV, agent="remote", episodes=3, agent_options={"remote": url, "timeout": 5}), out)
    done.wait(30)
    message = str(err.value)
    assert url in message and ("closed" in message or "cannot reach" in message), message
    kept = load_records(out)
    assert 1 <= len(kept) < 3 and set(kept) <= set(eval_seeds(3))
    # a new server: running the same evaluation again runs only the missing seeds
    proc, url2 = _serve("--agent", "tfp", "--checkpoint", str(checkpoint))
    try:
        ran = []
        evaluate(EvalConfig(env_id=ENV, agent="remote", episodes=3, agent_options={"remote": url2}), out,
                 on_episode=lambda r: ran.append(r["seed"]))
    finally:
        _stop(proc)
    assert sorted(ran) == sorted(set(eval_seeds(3)) - set(kept))


def test_a_server_that_does_not_answer_times_out_clearly(tmp_path):
    from websockets.sync.server import serve

    def silent(conn):  # reads the context, never answers
        conn.recv()
        time.sleep(5)

    with serve(silent, "127.0.0.1", 0) as server:
        threading.Thread(target=server.serve_forever, daemon=True).start()
        url = "ws://127.0.0.1:%d" % server.socket.getsockname()[1]
        with pytest.raises(ValueError, match=r"did not answer within 0.5 s \(asked for its agent\)"):
            evaluate(EvalConfig(env_id=ENV, agent="remote", episodes=1, agent_options={"remote": url, "timeout": 0.5}),
                     tmp_path / "silent")
        server.shutdown()


def test_bad_addresses_and_refusals_are_clear(checkpoint, tmp_path):
    with pytest.raises(ValueError, match="needs option remote = the policy server's ws://host:port"):
        evaluate(EvalConfig(env_id=ENV, agent="remote", episodes=1), tmp_path / "a")
    with pytest.raises(ValueError, match="cannot reach the policy server at ws://127.0.0.1:9"):
        evaluate(EvalConfig(env_id=ENV, agent="remote", episodes=1, agent_options={"remote": "ws://127.0.0.1:9",
                                                                                   "timeout": 2}), tmp_path / "b")
    out = subprocess.run([sys.executable, "-c", "from tfp_bench.cli import app; app()", "serve", "--agent", "oracle",
                          "--port", "0"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "is privileged" in " ".join(out.stdout.split())   # refused before it listens


def test_the_wire_format_is_openpis():
    arr = np.arange(6, dtype=np.float32).reshape(2, 3)
    raw = __import__("msgpack").unpackb(packb({"a": arr}), raw=False)
    assert raw["a"]["__ndarray__"] is True and raw["a"]["dtype"] == "<f4" and raw["a"]["shape"] == [2, 3]
    back = unpackb(packb({"a": arr, "s": np.float32(0.5), "f": 0.25}))
    assert np.array_equal(back["a"], arr) and back["s"] == 0.5 and isinstance(back["s"], np.float32)
    assert back["f"] == 0.25  # plain numbers stay msgpack's own
    with pytest.raises(ValueError, match="not a msgpack message"):
        unpackb(b"\xc1")
    with pytest.raises(TypeError, match="dtype <U1"):
        packb({"a": np.array(["x"])})
