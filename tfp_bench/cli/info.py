"""The commands that inform: list, describe, doctor."""

from __future__ import annotations

import importlib.metadata as md
import inspect
import os
import subprocess
import sys

import typer
from rich.markup import escape
from rich.table import Table

from tfp_bench.agents.memory import memory_names, memory_spec
from tfp_bench.agents.registry import available_agents
from tfp_bench.envs import SIMULATORS, TASKS, env_ids, rendering, task_spec
from tfp_bench.harness.executor import SCHEDULES
from tfp_bench.harness.results import RECORDED_PACKAGES

from .common import app, console, fail


@app.command("list")
def list_() -> None:
    """List environments, agents (with their memories) and executor schedules."""
    table = Table(title="environments (`tfp-bench describe ID` prints a task's description)")
    for col in ("id", "simulator", "max steps", "action", "obs modes"):
        table.add_column(col, no_wrap=col == "id", overflow="fold")
    for spec in TASKS.values():
        table.add_row(spec.id, spec.simulator, str(spec.max_episode_steps), spec.action_kind, ", ".join(spec.obs_modes))
    console.print(table)
    agents = Table(title="agents")
    for col in ("name", "built by", "memory"):
        agents.add_column(col, no_wrap=col == "name", overflow="fold")
    for name, target in sorted(available_agents().items()):
        mem = memory_spec(name) if name in memory_names() else None
        agents.add_row(name, escape(target), "" if mem is None else
                       f"{mem.summary} ({'reads dt' if mem.uses_dt else 'ignores dt'})")
    console.print(agents)
    console.print(f"schedules: {', '.join(SCHEDULES)}")


@app.command("describe")
def describe(env_id: str = typer.Argument(..., help="environment id (see `tfp-bench list`)")) -> None:
    """Print a task's description: its class docstring (task, randomizations, success, memory)."""
    try:
        spec = task_spec(env_id)
        cls = spec.env_class()
    except ValueError as exc:
        fail(str(exc))
    except ImportError as exc:
        extra = SIMULATORS[spec.simulator].extra
        fail(f"{env_id} needs the {spec.simulator} simulator ({exc})"
              + (f"; pip install -e '.[{extra}]'" if extra else ""))
    print(f"{spec.id}  ({spec.simulator}; {spec.max_episode_steps} steps; obs modes {', '.join(spec.obs_modes)}; "
          f"{spec.entry_point})\n")
    print(inspect.getdoc(cls) or "(no docstring)")


def _probe(code: str) -> tuple[bool, str]:
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return False, "timed out"
    return r.returncode == 0, (r.stdout.strip() or r.stderr.strip().splitlines()[-1:] or [""])[-1]


@app.command("doctor")
def doctor() -> None:
    """Report rendering backends, the Vulkan device, versions, and what to do when something is missing."""
    table = Table(title="tfp-bench doctor")
    for col in ("check", "result", "hint"):
        table.add_column(col)
    ok = True
    backend = rendering.GL_BACKEND or os.environ.get("MUJOCO_GL")
    good, msg = _probe("import tfp_bench, gymnasium as gym; e = gym.make('TFP/ObjectSwap-v0', obs_mode='rgb', "
                       "image_size=(32, 32)); o, _ = e.reset(seed=0); print(o['front_rgb'].shape)")
    table.add_row("MuJoCo rendering", f"ok ({backend})" if good else f"failed ({backend}): {escape(msg)}",
                  "" if good else "apt-get install libegl1 libgl1-mesa-dri libosmesa6, or set MUJOCO_GL=egl|osmesa")
    ok &= good
    # every simulator row: its readiness check, then (when ready) one reset of its first task
    for name, sim in SIMULATORS.items():
        ids = env_ids(name)
        good, msg = sim.ready()
        hint = "" if good or sim.extra is None else f"pip install -e '.[{sim.extra}]'"
        table.add_row(f"{name} simulator", f"ok: {escape(msg)}" if good else f"no: {escape(msg)}",
                      escape(hint))
        if good and ids and sim.extra is not None:
            good, msg = _probe(f"import tfp_bench, gymnasium as gym; e = gym.make({ids[0]!r}); "
                               f"o, _ = e.reset(seed=1_000_000); print(o['proprio'].shape)")
            table.add_row(f"{name} ({ids[0]} resets)", "ok" if good else f"failed: {escape(msg)}", escape(hint))

    extras = {p: name for name, sim in SIMULATORS.items() if sim.extra for p in sim.packages}
    for pkg in RECORDED_PACKAGES:
        try:
            table.add_row(pkg, md.version(pkg), "")
        except md.PackageNotFoundError:
            hint = f"pip install -e '.[{SIMULATORS[extras[pkg]].extra}]'" if pkg in extras else "bash scripts/setup.sh"
            table.add_row(pkg, "not installed", escape(hint))
    console.print(table)
    if not ok:
        raise typer.Exit(1)


if __name__ == "__main__":
    app()
