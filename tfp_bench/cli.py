"""The ``tfp-bench`` command line."""

from __future__ import annotations

import importlib.metadata as md
import os

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import track
from rich.table import Table

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="tfp-bench: memory-dependent manipulation benchmarks.")
console = Console()


@app.command("experts")
def experts(env_id: str = typer.Option("TFP/ObjectSwap-v0", "--env", help="environment id"),
            episodes: int = typer.Option(20, min=1, help="number of test-seed episodes"),
            obs_mode: str = typer.Option("state", help="state | rgb | state+rgb")) -> None:
    """Run the scripted expert on the first test seeds; print success with a Wilson 95% CI."""
    import gymnasium as gym

    import tfp_bench  # noqa: F401
    from tfp_bench.envs import check_env_id
    from tfp_bench.protocol import test_seeds
    from tfp_bench.rollout import run_expert_episode
    from tfp_bench.stats import wilson_interval

    try:
        check_env_id(env_id)
        env = gym.make(env_id, obs_mode=obs_mode)
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    outcomes = [run_expert_episode(env, env_id, s)
                for s in track(test_seeds(episodes), description=f"expert on {env_id}", console=console)]
    env.close()
    wins = sum(o.success for o in outcomes)
    est, lo, hi = wilson_interval(wins, len(outcomes)).as_percent()
    tags: dict[str, int] = {}
    for o in outcomes:
        if o.failure_tag:
            tags[o.failure_tag] = tags.get(o.failure_tag, 0) + 1
    table = Table(title="scripted expert")
    for col in ("env", "obs mode", "episodes", "success", "rate %", "Wilson 95% CI %", "failures"):
        table.add_column(col)
    table.add_row(env_id, obs_mode, str(len(outcomes)), str(wins), f"{est:.1f}", f"[{lo:.1f}, {hi:.1f}]",
                  ", ".join(f"{k}: {v}" for k, v in sorted(tags.items())) or "-")
    console.print(table)


@app.command("list")
def list_() -> None:
    """List the registered environments and observation modes."""
    from tfp_bench.envs import ENV_IDS, MAX_EPISODE_STEPS
    from tfp_bench.envs.a1.base import OBS_MODES

    table = Table(title="environments")
    table.add_column("id")
    table.add_column("max steps")
    table.add_column("obs modes")
    for env_id in ENV_IDS:
        table.add_row(env_id, str(MAX_EPISODE_STEPS[env_id]), ", ".join(OBS_MODES))
    console.print(table)


@app.command("doctor")
def doctor() -> None:
    """Report rendering backend and package versions, and what to do when something is missing."""
    from tfp_bench.envs import rendering

    backend = rendering.GL_BACKEND or os.environ.get("MUJOCO_GL")
    table = Table(title="tfp-bench doctor")
    table.add_column("check")
    table.add_column("result")
    table.add_column("hint")
    ok = True
    try:
        import mujoco
        import numpy as np

        m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size="0.1"/></worldbody></mujoco>')
        with mujoco.Renderer(m, 32, 32) as r:
            r.update_scene(mujoco.MjData(m))
            px = r.render()
        render_ok = px.shape == (32, 32, 3) and np.isfinite(px).all()
        table.add_row("MuJoCo rendering", f"ok ({backend})" if render_ok else "failed", "")
    except Exception as exc:  # report, never crash
        ok = False
        table.add_row("MuJoCo rendering", f"failed with {backend}: {exc}",
                      "install EGL (libegl1 libgl1-mesa-dri) or OSMesa (libosmesa6), or set MUJOCO_GL")
    for pkg in ("torch", "torchrl", "tensordict", "gymnasium", "mujoco", "numpy", "mani-skill", "sapien"):
        try:
            table.add_row(pkg, md.version(pkg), "")
        except md.PackageNotFoundError:
            table.add_row(pkg, "not installed", escape("pip install -e '.[maniskill]'") if pkg in ("mani-skill", "sapien") else "reinstall tfp-bench")
    console.print(table)
    if not ok:
        raise typer.Exit(1)


if __name__ == "__main__":
    app()
