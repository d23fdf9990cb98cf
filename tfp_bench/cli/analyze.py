"""``tfp-bench analyze``: the paper's mechanistic analyses on run folders evaluated with
``--record-memory`` (write-gain event alignment; hidden-state intervention)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from tfp_bench.agents.checkpoint import load_checkpoint
from tfp_bench.agents.model import MemoryPolicy
from tfp_bench.analysis.figures import gain_figure, intervention_figure
from tfp_bench.analysis.gains import GainConfig, analyze_gains
from tfp_bench.analysis.intervention import InterventionConfig, analyze_intervention
from tfp_bench.core.io import write_json_atomic
from tfp_bench.harness.memory_trace import load_traces
from tfp_bench.harness.results import file_sha256

from .common import app, console, fail

analyze_app = typer.Typer(help="mechanistic analyses of recorded runs (evaluate with --record-memory first)",
                          no_args_is_help=True)
app.add_typer(analyze_app, name="analyze")


def _out_dir(out: str, runs: list[str]) -> Path:
    return Path(out) if out else Path(runs[0]) / "analysis"


def _run_label(run: Path) -> str:
    try:
        doc = json.loads((run / "run.json").read_text())
        return f"{doc['agent']} on {doc['env_id']}"
    except (OSError, ValueError, KeyError):
        return run.name


@analyze_app.command("gains")
def gains_(runs: list[str] = typer.Argument(..., help="run folders evaluated with --record-memory"),
           all_episodes: bool = typer.Option(False, "--all-episodes", help="use failed rollouts too (default: "
                                             "successful rollouts only, as the paper)"),
           window: int = typer.Option(6, min=0, help="queries each side of an event for its peak"),
           exclude: int = typer.Option(8, min=0, help="the baseline keeps queries farther than this from events"),
           bootstrap: int = typer.Option(2000, min=1, help="bootstrap resamples (over rollouts)"),
           out: str = typer.Option("", help="output folder (default <first run>/analysis)")) -> None:
    """Write-gain event alignment: the peak change of the LTC write gain around the env's
    events against a far non-event baseline; writes gains.json and gains.png."""
    try:
        cfg = GainConfig(window=window, exclude=exclude, bootstrap=bootstrap)
        traces = [t for r in runs for t in load_traces(r, successful_only=not all_episodes)]
        if not traces:
            raise ValueError(f"none of the episodes of {', '.join(runs)} succeeded; --all-episodes uses failed "
                             "rollouts too")
        result = analyze_gains(traces, cfg)
    except ValueError as exc:
        fail(str(exc))
    labels = sorted({_run_label(Path(r)) for r in runs})
    result = {"runs": [str(r) for r in runs], "label": "; ".join(labels), **result}
    dest = _out_dir(out, runs)
    write_json_atomic(dest / "gains.json", result)
    fig = gain_figure(result, dest / "gains.png", title=result["label"])
    ci = result["ratio_ci95"]
    why = "the gate does not vary" if result["gate_constant"] else "no far baseline, or D is 0 there"
    ratio = f"undefined ({why})" if result["ratio"] is None else (
        f"{result['ratio']:.2f}x" + (f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else ""))
    matched = result["matched_ratio"]
    console.print(f"{result['label']}: {result['events']} events in {result['rollouts']} rollouts; ratio {ratio}; "
                  f"width-matched {'n/a' if matched is None else f'{matched:.2f}x'}; peak lag "
                  f"{result['lag_mean']:+.2f} queries (mean), {result['lag_median']:+.1f} (median); against "
                  f"shuffled labels {result['event_vs_shuffled']:.2f}x (p = {result['shuffled_p']:.3f})")
    console.print(f"wrote {dest / 'gains.json'} and {fig}")


@analyze_app.command("intervention")
def intervention_(run: str = typer.Argument(..., help="a run folder evaluated with --record-memory"),
                  seed: int = typer.Option(-1, help="episode (test seed) to use (default: the first successful "
                                           "one with enough queries)"),
                  timesteps: int = typer.Option(25, min=2, help="consecutive queries whose beliefs are swapped in"),
                  noise_seed: int = typer.Option(0, help="seed of the flow noise shared by every decode"),
                  checkpoint: str = typer.Option("", help="the weights (default: the path the trace recorded, "
                                                 "checked against the run's sha256 either way)"),
                  out: str = typer.Option("", help="output folder (default <run>/analysis)")) -> None:
    """Same-observation hidden-state intervention: decode one observation with the beliefs
    of consecutive queries and the same noise; writes intervention.json and .png."""
    try:
        cfg = InterventionConfig(timesteps=timesteps, noise_seed=noise_seed)
        traces = load_traces(run)
        if seed >= 0:
            picked = [t for t in traces if t.seed == seed]
            if not picked:
                raise ValueError(f"run folder {run} has no episode with seed {seed}")
        else:
            picked = [t for t in traces if t.success and t.queries >= timesteps] or \
                     [t for t in traces if t.queries >= timesteps]
            if not picked:
                raise ValueError(f"no episode of {run} has {timesteps} queries")
        trace = picked[0]
        ck_path = checkpoint or trace.meta.get("checkpoint")
        if not ck_path:
            raise ValueError(f"the trace of {run} names no checkpoint: the intervention needs a learned agent")
        stored = json.loads((Path(run) / "run.json").read_text()).get("checkpoint_sha256")
        if stored and file_sha256(ck_path) != stored:
            raise ValueError(f"checkpoint {ck_path} is not the one {run} was evaluated with (sha256 differs)")
        policy = MemoryPolicy.from_checkpoint(load_checkpoint(ck_path)).eval()
        result = analyze_intervention(policy, trace, cfg)
    except OSError as exc:
        fail(f"{exc}; give the weights with --checkpoint")
    except ValueError as exc:
        fail(str(exc))
    label = _run_label(Path(run))
    result = {"run": str(run), "label": label, **result}
    dest = _out_dir(out, [run])
    write_json_atomic(dest / "intervention.json", result)
    fig = intervention_figure(result, dest / "intervention.png", title=label)
    p, a, b = result["pairs"], result["adjacent_pairs"], result["adjacent_belief_l2"]
    console.print(f"{label}, seed {result['seed']}: {p['n']} pairs: mean {p['mean']:.4f}, median {p['median']:.4f}, "
                  f"max {p['max']:.4f}; adjacent pairs median {a['median']:.4f}; adjacent belief L2 median "
                  f"{b['median']:.4f}")
    console.print(f"wrote {dest / 'intervention.json'} and {fig}")
