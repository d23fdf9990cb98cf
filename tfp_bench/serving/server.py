"""A policy server: any tfp-bench agent served over a websocket, so that evaluation workers
on CPU machines query a model that runs elsewhere (``tfp-bench serve``; the client is
``tfp_bench.agents.remote.RemoteAgent``). The framing is openpi's (websocket, binary
msgpack frames with NumPy arrays as in ``tfp_bench.core.wire``, metadata sent first);
the messages carry what the agent interface needs.

Protocol (``PROTOCOL``), one agent per connection:

1. client -> ``{"context": {env_id, obs_mode, horizon, action_low, action_high,
   control_dt}}``, the :class:`~tfp_bench.agents.base.AgentContext` minus its options (the
   server's own options, e.g. the checkpoint, complete it);
2. server -> metadata ``{"protocol", "agent", "config", "checkpoint_sha256",
   "weights_sha256", "privileged"}``,
   or ``{"error": message}`` when it cannot build the agent;
3. then, per episode, client -> ``{"reset": {"rng": streams}}`` (the episode's agent
   streams, ``EpisodeRng.to_wire()``: never its seed), server -> ``{"ok": true}``; per query,
   client -> ``{"obs": {...}, "dt": seconds, "instruction": text}``, server ->
   ``{"actions": (H, Da) float32, "memory": (d_h,) or absent}``; a request that fails gets
   ``{"error": message}`` and the connection stays open.

The server does not step any env: the executor, its dt and the results stay on the client.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from tfp_bench.agents.base import AgentContext
from tfp_bench.agents.registry import make_agent
from tfp_bench.core.seeds import EpisodeRng
from tfp_bench.core.wire import PROTOCOL, packb, unpackb
from tfp_bench.harness.results import file_sha256

CONTEXT_KEYS = ("env_id", "obs_mode", "horizon", "action_low", "action_high", "control_dt")


def build_served_agent(name: str, context: Any, options: dict[str, Any]):
    """The agent ``name`` for a client's context (ValueError naming what is wrong)."""
    if not isinstance(context, dict) or any(k not in context for k in CONTEXT_KEYS):
        raise ValueError(f"the first message must be {{'context': {{{', '.join(CONTEXT_KEYS)}}}}}, got {context!r}")
    ctx = AgentContext(env_id=str(context["env_id"]), obs_mode=str(context["obs_mode"]),
                       horizon=int(context["horizon"]), action_low=tuple(float(v) for v in context["action_low"]),
                       action_high=tuple(float(v) for v in context["action_high"]),
                       control_dt=float(context["control_dt"]), options=dict(options))
    agent = make_agent(name, ctx)
    if agent.privileged:
        raise ValueError(f"agent {name!r} is privileged (it reads the simulator): it cannot be served")
    return agent


def metadata(agent) -> dict[str, Any]:
    return {"protocol": PROTOCOL, "agent": agent.name, "config": agent.config(),
            "checkpoint_sha256": file_sha256(agent.checkpoint_path()), "weights_sha256": agent.weights_sha256(),
            "privileged": agent.privileged}


def answer(agent, request: Any) -> dict[str, Any]:
    """The reply to one request of step 3 (ValueError for a malformed one)."""
    if not isinstance(request, dict):
        raise ValueError(f"a request must be a map, got {type(request).__name__}")
    if "reset" in request:
        reset = request["reset"]
        if not isinstance(reset, dict) or "rng" not in reset:
            raise ValueError(f"a reset must be {{'reset': {{'rng': streams}}}} (the episode's streams, protocol "
                             f"{PROTOCOL}; a seed is never sent), got {{'reset': {reset!r:.60}}}")
        agent.reset(EpisodeRng.from_wire(reset["rng"]))
        return {"ok": True}
    if "obs" in request:
        obs = dict(request["obs"])
        instruction = str(request.get("instruction", obs.get("instruction", "")))
        obs["instruction"] = instruction
        chunk = np.asarray(agent.act(obs, float(request["dt"]), instruction), dtype=np.float32)
        out: dict[str, Any] = {"actions": chunk}
        mem = agent.memory_state()
        if mem is not None:
            out["memory"] = np.asarray(mem, dtype=np.float32)
        return out
    raise ValueError(f"unknown request with keys {sorted(request)}; expected 'reset' or 'obs'")


def handle(connection, name: str, options: dict[str, Any]) -> None:
    """Serve one client connection (steps 1-3 of the protocol)."""
    from websockets.exceptions import ConnectionClosed

    try:
        hello = unpackb(connection.recv())
        try:
            agent = build_served_agent(name, hello.get("context") if isinstance(hello, dict) else None, options)
        except ValueError as exc:
            connection.send(packb({"error": str(exc)}))
            return
        connection.send(packb(metadata(agent)))
        while True:
            try:
                reply = answer(agent, unpackb(connection.recv()))
            except ValueError as exc:
                reply = {"error": str(exc)}
            connection.send(packb(reply))
    except ConnectionClosed:
        return


def serve(name: str, options: dict[str, Any], host: str = "127.0.0.1", port: int = 8000,
          ready: Callable[[str], None] | None = None, stop: threading.Event | None = None) -> None:
    """Serve agent ``name`` (built with ``options``) until ``stop`` is set or the process
    ends; ``ready`` gets the ``ws://host:port`` address once it listens (port 0 picks one)."""
    from websockets.sync.server import serve as ws_serve

    with ws_serve(lambda conn: handle(conn, name, options), host, port, max_size=2 ** 26,
                  compression=None) as server:
        bound = server.socket.getsockname()
        if ready is not None:
            ready(f"ws://{bound[0]}:{bound[1]}")
        if stop is None:
            server.serve_forever()
        else:
            thread = threading.Thread(target=server.serve_forever, daemon=True)
            thread.start()
            stop.wait()
            server.shutdown()
