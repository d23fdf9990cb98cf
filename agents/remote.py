"""An agent that runs elsewhere: each query goes to a policy server
(``tfp-bench serve``, ``tfp_bench.serving.server``) over a websocket, as openpi's clients
query a model served on a GPU machine. The executor, its dt and the results stay here.

``ctx.options``: ``remote`` the server's ``ws://host:port`` (required), ``timeout`` the
seconds to wait for a connection or an answer (default 30). A server that does not
answer in time, or a connection that drops, raises :class:`~tfp_bench.agents.base.AgentError`
naming the server and what it was asked: the evaluation writes every other episode and
names the failed seeds, and running it again runs only those, on a new connection.
"""

from __future__ import annotations

import os

from collections.abc import Mapping
from typing import Any

import numpy as np

from tfp_bench.agents.base import Agent, AgentContext, AgentError
from tfp_bench.core.seeds import EpisodeRng
from tfp_bench.core.wire import PROTOCOL, packb, unpackb

DEFAULT_TIMEOUT = 30.0

#: the longest belief vector a served agent may report per query (it goes into memory traces)
MAX_MEMORY_DIM = 4096


class RemoteAgent(Agent):
    """The agent a policy server serves, queried once per executor query."""

    name = "remote"

    def __init__(self, ctx: AgentContext) -> None:
        super().__init__(ctx)
        url = ctx.options.get("remote")
        if not isinstance(url, str) or not url.startswith(("ws://", "wss://")):
            raise ValueError(f"agent 'remote' needs option remote = the policy server's ws://host:port, got {url!r}")
        timeout = ctx.options.get("timeout", DEFAULT_TIMEOUT)
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not 0 < timeout < float("inf"):
            raise ValueError(f"option timeout must be a number of seconds > 0, got {timeout!r}")
        self.url, self.timeout = url, float(timeout)
        self._memory: np.ndarray | None = None
        self._connect()

    def _connect(self) -> None:
        from websockets.sync.client import connect

        try:
            self._conn = connect(self.url, open_timeout=self.timeout, close_timeout=1, max_size=2 ** 26,
                                 compression=None).__enter__()  # held open across episodes; closed by close()
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"cannot reach the policy server at {self.url}: {type(exc).__name__}: {exc}") from exc
        c = self.ctx
        hello: dict[str, Any] = {"context": {"env_id": c.env_id, "obs_mode": c.obs_mode, "horizon": c.horizon,
                                             "action_low": list(c.action_low), "action_high": list(c.action_high),
                                             "control_dt": c.control_dt}}
        token = c.options.get("token") or os.environ.get("TFP_SERVE_TOKEN")
        if token:
            hello["token"] = str(token)
        meta = self._ask(hello, "its agent", error=ValueError)
        if meta.get("protocol") != PROTOCOL:
            raise ValueError(f"the server at {self.url} speaks {meta.get('protocol')!r}, this client {PROTOCOL!r}")
        self.served = {k: meta.get(k) for k in ("agent", "config", "checkpoint_sha256")}
        self._weights = meta.get("weights_sha256")  # absent from servers older than the field

    def _ask(self, message: dict[str, Any], what: str, error: type[Exception] = AgentError) -> dict[str, Any]:
        """Send one message and return the server's answer, or raise ``error`` saying why not."""
        from websockets.exceptions import ConnectionClosed

        try:
            self._conn.send(packb(message))
            reply = unpackb(self._conn.recv(timeout=self.timeout))
        except TimeoutError as exc:
            raise error(f"the policy server at {self.url} did not answer within {self.timeout:g} s (asked for "
                        f"{what})") from exc
        except ConnectionClosed as exc:
            raise error(f"the connection to the policy server at {self.url} closed (asked for {what}): {exc}") from exc
        except ValueError as exc:
            raise error(f"the policy server at {self.url} sent something unreadable (asked for {what}): {exc}") from exc
        if not isinstance(reply, dict):
            raise error(f"the policy server at {self.url} answered {type(reply).__name__}, expected a map")
        if "error" in reply:
            raise error(f"the policy server at {self.url} refused (asked for {what}): {reply['error']}")
        return reply

    def reset(self, rng: EpisodeRng) -> None:
        self._memory = None
        self._ask({"reset": {"rng": rng.to_wire()}}, "a reset")

    def act(self, obs: Mapping[str, Any], dt: float, instruction: str) -> np.ndarray:
        sent = {k: np.asarray(v) for k, v in obs.items() if k != "instruction"}
        reply = self._ask({"obs": sent, "dt": float(dt), "instruction": str(instruction)}, "a chunk")
        if "actions" not in reply:
            raise AgentError(f"the policy server at {self.url} answered without 'actions' (keys {sorted(reply)})")
        memory = reply.get("memory")
        if memory is not None:
            memory = np.asarray(memory)
            if memory.dtype.kind not in "fiu" or memory.ndim != 1 or not 0 < memory.size <= MAX_MEMORY_DIM:
                raise AgentError(f"the policy server at {self.url} sent a 'memory' of shape {memory.shape} and dtype "
                                 f"{memory.dtype}; expected a real vector of 1 to {MAX_MEMORY_DIM} values")
            if not np.isfinite(memory).all():
                raise AgentError(f"the policy server at {self.url} sent a 'memory' with NaN or inf values")
        self._memory = memory
        return np.asarray(reply["actions"])

    def memory_state(self) -> np.ndarray | None:
        return None if self._memory is None else np.asarray(self._memory)

    def config(self) -> dict[str, Any]:
        """The served agent's identity (so results of two servers never mix)."""
        return {"served": self.served}

    def weights_sha256(self) -> str | None:
        """The served weights' hash, as the server reports it."""
        return None if self._weights is None else str(self._weights)

    def close(self) -> None:
        self._conn.close()
