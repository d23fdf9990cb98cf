"""A policy server takes whatever reaches its port: every malformed or out-of-bounds frame
gets an error frame (the connection stays up, the server logs no traceback), a bad hello
is answered and closed, a shared token is enforced, connections are limited and idle ones
closed, and agents that cannot be served are refused before it listens."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from tfp_bench.core.seeds import EpisodeRng
from tfp_bench.core.wire import packb, unpackb
from tfp_bench.serving.limits import ServerLimits
from tfp_bench.serving.server import serve

ENV = "TFP/ObjectSwap-v2"
CONTEXT = {"env_id": ENV, "obs_mode": "state", "horizon": 10, "action_low": [-1.0] * 5, "action_high": [1.0] * 5,
           "control_dt": 0.05}
TOKEN = "a-shared-token-of-24-chars"


@pytest.fixture()
def server(request):
    """A served ``random`` agent in a thread: (url, stop); ``request.param`` = serve kwargs."""
    kwargs = getattr(request, "param", {})
    ready, stop = threading.Event(), threading.Event()
    box = {}

    def run():
        serve("random", {}, "127.0.0.1", 0, ready=lambda url: (box.update(url=url), ready.set()), stop=stop, **kwargs)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    assert ready.wait(30)
    yield box["url"]
    stop.set()
    thread.join(10)


def _connect(url):
    from websockets.sync.client import connect

    return connect(url, open_timeout=10, max_size=2**26, compression=None)


def _ask(conn, message):
    conn.send(packb(message) if not isinstance(message, bytes) else message)
    return unpackb(conn.recv(timeout=10))


def _open(url, **hello):
    conn = _connect(url)
    meta = _ask(conn, {"context": CONTEXT, **hello})
    assert "error" not in meta, meta
    return conn


GOOD_OBS = {"proprio": np.zeros(7, np.float32)}
BAD_FRAMES = [
    ({"reset": None}, "a reset must be"),
    ({"obs": GOOD_OBS}, "'dt' is missing"),
    ({"obs": GOOD_OBS, "dt": None}, "'dt' must be a finite number"),
    ({"obs": GOOD_OBS, "dt": float("nan")}, "'dt' must be a finite number"),
    ({"obs": GOOD_OBS, "dt": -1.0}, "'dt' must be a finite number"),
    ({"obs": GOOD_OBS, "dt": 1e9}, "'dt' must be a finite number"),
    ({"obs": 5, "dt": 0.5}, "'obs' must be a map"),
    ({"obs": {"proprio": np.full(7, np.nan, np.float32)}, "dt": 0.5}, "NaN or inf"),
    ({"obs": {"proprio": "text"}, "dt": 0.5}, "must be a numeric array"),
    ({"obs": {"proprio": np.zeros(4_000_000, np.float32)}, "dt": 0.5}, "at most"),
    ({"obs": GOOD_OBS, "dt": 0.5, "instruction": 7}, "'instruction' must be a string"),
    ({"nothing": 1}, "expected 'reset' or 'obs'"),
    ([1, 2, 3], "a request must be a map"),
    (b"\xc1 not msgpack", ""),
    ({"obs": {"proprio": [0] * 100_000}, "dt": 0.5}, "max_array_len"),   # would decode to ~10x its bytes
]


@pytest.mark.parametrize("frame,says", BAD_FRAMES)
def test_every_malformed_frame_gets_an_error_frame_and_the_connection_stays(server, frame, says):
    conn = _open(server)
    reply = _ask(conn, frame)
    assert "error" in reply and says in reply["error"], reply
    assert _ask(conn, {"reset": {"rng": EpisodeRng.of_episode(3).to_wire()}}) == {"ok": True}
    conn.close()


@pytest.mark.parametrize("context,says", [
    ({**CONTEXT, "horizon": 2**30}, "'horizon' must be an integer in [1, 256]"),
    ({**CONTEXT, "horizon": 0}, "'horizon' must be"),
    ({**CONTEXT, "env_id": "TFP/Nope-v0"}, "TFP/Nope-v0"),
    ({**CONTEXT, "control_dt": float("nan")}, "'control_dt' must be a finite number"),
    ({**CONTEXT, "action_low": [1.0] * 5}, "low < high"),
    ({**CONTEXT, "action_low": [0.0] * 1000}, "'action_low' must be a list of 1 to 64"),
    ({**CONTEXT, "action_low": [0.0] * 10**5}, "max_array_len"),
    ({k: v for k, v in CONTEXT.items() if k != "horizon"}, "the first message must be"),
])
def test_a_bad_context_is_answered_then_closed(server, context, says):
    from websockets.exceptions import ConnectionClosed

    conn = _connect(server)
    reply = _ask(conn, {"context": context})
    assert says in reply.get("error", ""), reply
    with pytest.raises(ConnectionClosed):
        conn.recv(timeout=10)


@pytest.mark.parametrize("server", [{"token": TOKEN}], indirect=True)
def test_a_shared_token_is_required_when_set(server):
    conn = _connect(server)
    assert "shared token" in _ask(conn, {"context": CONTEXT}).get("error", "")
    conn = _connect(server)
    assert "shared token" in _ask(conn, {"context": CONTEXT, "token": "x" * 24}).get("error", "")
    conn = _open(server, token=TOKEN)
    assert _ask(conn, {"reset": {"rng": EpisodeRng.of_episode(1).to_wire()}}) == {"ok": True}


@pytest.mark.parametrize("server", [{"limits": ServerLimits(max_connections=2, idle_timeout_s=1.0)}], indirect=True)
def test_connections_are_limited_and_idle_ones_closed(server):
    first, second = _open(server), _open(server)
    third = _connect(server)
    assert "busy" in unpackb(third.recv(timeout=10))["error"]
    idle = unpackb(first.recv(timeout=10))                    # sent nothing for a second
    assert "idle" in idle["error"]
    second.close()


def test_agents_that_cannot_be_served_are_refused_before_listening():
    for name, says in (("oracle", "is privileged"), ("remote", "cannot be served"), ("nope", "unknown agent")):
        with pytest.raises(ValueError, match=says):
            serve(name, {}, "127.0.0.1", 0)
    with pytest.raises(ValueError, match="at least 16 characters"):
        serve("random", {}, "127.0.0.1", 0, token="short")


def test_a_non_loopback_address_without_a_token_is_served_with_a_warning(caplog):
    ready, stop = threading.Event(), threading.Event()
    thread = threading.Thread(target=serve, args=("random", {}, "0.0.0.0", 0), daemon=True,
                              kwargs={"ready": lambda url: ready.set(), "stop": stop})
    with caplog.at_level("WARNING", logger="tfp_bench.serve"):
        thread.start()
        assert ready.wait(30)
        stop.set()
        thread.join(10)
    assert any("without a token" in r.getMessage() for r in caplog.records)


def test_a_frame_of_many_small_items_is_refused_before_it_grows_in_memory():
    """A 15.5 MiB frame of 250 lists of 65,000 zeros decoded to a 126 MiB peak (8x) before
    the total item bound; it is refused now, at a fraction of its own size."""
    import tracemalloc

    import msgpack

    frame = msgpack.packb({"obs": {f"k{i}": [0] * 65_000 for i in range(250)}, "dt": 0.5})
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match="list and map items in one message"):
            unpackb(frame)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < len(frame), (peak, len(frame))
    image = np.zeros((2, 256, 256, 3), np.uint8)   # arrays travel as bytes: any size within the frame cap
    assert (unpackb(packb({"obs": {"rgb": image}, "dt": 0.5}))["obs"]["rgb"] == image).all()
