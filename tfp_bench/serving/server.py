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

Every frame is untrusted (``tfp_bench.serving.limits``): each field is checked, a malformed
or out-of-bounds one gets ``{"error": ...}`` (never a dropped connection with a traceback),
at most ``max_connections`` clients are served at once, idle ones are closed after
``idle_timeout_s``, and with a shared ``token`` the first message must carry it
(``{"context": ..., "token": ...}``). Agents that cannot be served (privileged ones, the
remote client) are refused at start-up.
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from tfp_bench.agents.base import AgentContext
from tfp_bench.agents.registry import check_agent_class, make_agent, resolve_agent
from tfp_bench.core.seeds import EpisodeRng
from tfp_bench.core.wire import PROTOCOL, packb, unpackb
from tfp_bench.harness.results import file_sha256
from tfp_bench.serving.limits import ServerLimits, check_context, check_dt, check_obs, check_text

log = logging.getLogger("tfp_bench.serve")

CONTEXT_KEYS = ("env_id", "obs_mode", "horizon", "action_low", "action_high", "control_dt")


def check_servable(name: str) -> None:
    """ValueError, before the server listens, for an agent that cannot be served."""
    if name == "remote":
        raise ValueError("the remote agent cannot be served (it is the client)")
    cls = check_agent_class(name, resolve_agent(name))
    if getattr(cls, "privileged", False):
        raise ValueError(f"agent {name!r} is privileged (it reads the simulator): it cannot be served")


def build_served_agent(name: str, context: Any, options: dict[str, Any], limits: ServerLimits = ServerLimits()):
    """The agent ``name`` for a client's context (ValueError naming what is wrong)."""
    c = check_context(context, limits, CONTEXT_KEYS)
    ctx = AgentContext(env_id=c["env_id"], obs_mode=c["obs_mode"], horizon=c["horizon"], action_low=c["action_low"],
                       action_high=c["action_high"], control_dt=c["control_dt"], options=dict(options))
    agent = make_agent(name, ctx)
    if agent.privileged:
        raise ValueError(f"agent {name!r} is privileged (it reads the simulator): it cannot be served")
    return agent


def metadata(agent) -> dict[str, Any]:
    return {"protocol": PROTOCOL, "agent": agent.name, "config": agent.config(),
            "checkpoint_sha256": file_sha256(agent.checkpoint_path()), "weights_sha256": agent.weights_sha256(),
            "privileged": agent.privileged}


def answer(agent, request: Any, limits: ServerLimits = ServerLimits()) -> dict[str, Any]:
    """The reply to one request of step 3 (ValueError for a malformed one)."""
    if not isinstance(request, dict):
        raise ValueError(f"a request must be a map, got {type(request).__name__}")
    if "reset" in request:
        reset = request["reset"]
        if not isinstance(reset, dict) or "rng" not in reset:
            raise ValueError(f"a reset must be {{'reset': {{'rng': streams}}}} (the episode's streams, protocol "
                             f"{PROTOCOL}; a seed is never sent), got {{'reset': {str(reset)[:60]}}}")
        agent.reset(EpisodeRng.from_wire(reset["rng"]))
        return {"ok": True}
    if "obs" in request:
        if "dt" not in request:
            raise ValueError("a query must be {'obs': {...}, 'dt': seconds, 'instruction': text}; 'dt' is missing")
        dt = check_dt(request["dt"], limits)
        obs: dict[str, Any] = dict(check_obs(request["obs"], limits))
        raw = request.get("instruction", request["obs"].get("instruction", ""))
        instruction = check_text(raw, "instruction", limits)
        obs["instruction"] = instruction
        chunk = np.asarray(agent.act(obs, dt, instruction), dtype=np.float32)
        out: dict[str, Any] = {"actions": chunk}
        mem = agent.memory_state()
        if mem is not None:
            out["memory"] = np.asarray(mem, dtype=np.float32)
        return out
    raise ValueError(f"unknown request with keys {sorted(map(str, request))[:8]}; expected 'reset' or 'obs'")


def _error(exc: BaseException) -> dict[str, str]:
    """The error frame of a failed request: the message, never a traceback."""
    return {"error": str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"}


def handle(connection, name: str, options: dict[str, Any], limits: ServerLimits = ServerLimits(),
           token: str | None = None) -> None:
    """Serve one client connection (steps 1-3 of the protocol). Every failure of a request
    is answered with an error frame; a bad hello (or token) is answered, then closed."""
    from websockets.exceptions import ConnectionClosed

    try:
        try:
            hello = unpackb(connection.recv(timeout=limits.idle_timeout_s))
            if token is not None:
                sent = hello.get("token") if isinstance(hello, dict) else None
                if not isinstance(sent, str) or not hmac.compare_digest(sent.encode(), token.encode()):
                    raise PermissionError("this server needs its shared token in the first message "
                                          "({'context': ..., 'token': ...}); the one sent was missing or wrong")
            agent = build_served_agent(name, hello.get("context") if isinstance(hello, dict) else None, options,
                                       limits)
        except TimeoutError:
            return
        except ConnectionClosed:
            raise
        except Exception as exc:  # noqa: BLE001  (anything a hostile hello causes: answered, then closed)
            connection.send(packb(_error(exc)))
            return
        connection.send(packb(metadata(agent)))
        while True:
            try:
                message = connection.recv(timeout=limits.idle_timeout_s)
            except TimeoutError:
                connection.send(packb({"error": f"idle for {limits.idle_timeout_s:g} s: closing the connection"}))
                return
            try:
                reply = answer(agent, unpackb(message), limits)
            except Exception as exc:  # noqa: BLE001  (a malformed frame or an agent failure: an error frame)
                reply = _error(exc)
            connection.send(packb(reply))
    except ConnectionClosed:
        return


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def serve(name: str, options: dict[str, Any], host: str = "127.0.0.1", port: int = 8000,
          ready: Callable[[str], None] | None = None, stop: threading.Event | None = None,
          limits: ServerLimits = ServerLimits(), token: str | None = None) -> None:
    """Serve agent ``name`` (built with ``options``) until ``stop`` is set or the process
    ends; ``ready`` gets the ``ws://host:port`` address once it listens (port 0 picks one).
    An agent that cannot be served is refused before listening (ValueError); a
    non-loopback ``host`` without a ``token`` is served with a warning (anyone who can
    reach the port can query the agent)."""
    from websockets.sync.server import serve as ws_serve

    check_servable(name)
    if token is not None and len(token) < 16:
        raise ValueError(f"a shared token must be at least 16 characters, got {len(token)}")
    if not _loopback(host) and token is None:
        log.warning("serving %s on %s without a token: anyone who can reach this port can query the agent "
                    "(pass --token, or bind 127.0.0.1)", name, host)
    slots = threading.BoundedSemaphore(limits.max_connections)

    def on_connection(conn) -> None:
        if not slots.acquire(blocking=False):
            conn.send(packb({"error": f"the server is busy ({limits.max_connections} connections); try again later"}))
            return
        try:
            handle(conn, name, options, limits, token)
        finally:
            slots.release()

    with ws_serve(on_connection, host, port, max_size=limits.max_frame_bytes, compression=None) as server:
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
