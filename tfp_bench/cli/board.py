"""The leaderboard's commands: submit, render, compare, verify by re-running."""

from __future__ import annotations

import secrets

import numpy as np
import typer
from rich.markup import escape

from tfp_bench.board.compare import comparison_table, load_results, pooled_table
from tfp_bench.board.failure_table import failure_table
from tfp_bench.board.leaderboard import SubmissionError, render, submit
from tfp_bench.board.marks import MarkKept, load_marks
from tfp_bench.board.replay import VerificationError, draw_seeds, fresh_check, load_document, mark_verified, verify
from tfp_bench.cli.progress import make_progress
from tfp_bench.pipeline.sweep import SweepStopped, collect_needed, load_spec, merged_tables, plan, run_sweep

from . import common

#: fresh-seed episodes of ``verify`` (against a 100-episode entry, Fisher's exact test at
#: p < 0.01 tells 100% from 60% about 99% of the time with 30)
DEFAULT_FRESH = 30
from .common import app, console, fail, leaderboard_root


@app.command("leaderboard")
def leaderboard_(root: str = typer.Option("", help="leaderboard folder (default ./leaderboards)")) -> None:
    """Render LEADERBOARD.md and index.html of a leaderboard folder from its entries, and the
    results table of the README.md beside the folder (only between its results markers)."""
    board = leaderboard_root(root, must_exist=True)
    md_path, html_path = render(board)
    console.print(f"rendered {md_path} and {html_path}")
    _, refused = load_marks(board)
    if refused:
        console.print(f"[red]refused {len(refused)} verified mark(s)[/red] (not shown; re-run `tfp-bench verify`):")
        for key, why in refused.items():
            console.print(f"  - {escape(key)}: {escape(why)}")
        raise typer.Exit(1)


@app.command("compare")
def compare_(results: list[str] = typer.Argument(..., help="results.json files of one env"),
             baseline: str = typer.Option("reactive", help="agent the differences are taken against"),
             pool: bool = typer.Option(False, help="one row per agent and schedule, pooled over the files' "
                                       "training seeds (per-seed rates shown)"),
             failures: bool = typer.Option(False, "--failures", help="the failure-tag table instead (failed "
                                           "episodes by Stage / Repeat / Target / Exec, as the paper's)")) -> None:
    """Print a markdown table: success, Wilson 95% CI, difference to a baseline, failure tags."""
    try:
        docs = load_results(results)
        print(failure_table(docs) if failures else (pooled_table if pool else comparison_table)(docs, baseline))
    except ValueError as exc:
        fail(str(exc))


@app.command("submit")
def submit_(results: str = typer.Argument(..., help="path of a results.json"),
            root: str = typer.Option("", help="leaderboard folder (default ./leaderboards)"),
            replace: bool = typer.Option(False, help="replace an existing entry of the same agent"),
            allow_dirty: bool = typer.Option(False, help="accept a file evaluated from a modified (dirty) tree; "
                                             "the leaderboard flags it")) -> None:
    """Validate a results file and add it to the leaderboard (every problem is listed)."""
    dest_root = leaderboard_root(root, must_exist=False)
    try:
        dest = submit(results, dest_root, replace=replace, allow_dirty=allow_dirty)
    except SubmissionError as exc:
        console.print(f"[red]rejected[/red] {escape(results)}:")
        for q in exc.problems:
            console.print(f"  - {escape(q)}")
        raise typer.Exit(1)
    render(dest_root)
    console.print(f"accepted -> {dest}")


@app.command("verify")
def verify_(results: str = typer.Argument(..., help="a results.json (a leaderboard entry or a run's)"),
            episodes: int = typer.Option(0, min=0, help="how many of the file's seeds to replay (default 0: all)"),
            seeds: str = typer.Option("", help="comma-separated seeds to replay instead"),
            draw_seed: int = typer.Option(-1, help="seed of the random draw of --episodes seeds (default: fresh, "
                                          "printed)"),
            fresh: int = typer.Option(DEFAULT_FRESH, min=0, help="episodes on seeds drawn now, published nowhere, "
                                      "whose success rate must agree with the entry's (0: skip)"),
            trust_code: bool = typer.Option(False, "--trust-code", help="allow an entry naming an agent module "
                                            "from outside tfp-bench (re-running it runs that code)"),
            checkpoint: list[str] = typer.Option([], help="checkpoint file or folder to search by sha256, "
                                                 "then by weights or recipe (repeatable; ./checkpoints is always "
                                                 "searched)"),
            root: str = typer.Option("", help="leaderboard folder whose verified marks to update "
                                     "(default ./leaderboards, when the file is one of its entries)")) -> None:
    """Re-run a results file with its agent and checkpoint: replay its seeds (every
    per-episode field must be the same), then run fresh seeds (the success rate must agree);
    exit 1 if either check fails. A passing entry of the leaderboard gets a mark with its
    evidence."""
    try:
        doc = load_document(results)
        all_seeds = [int(x) for x in doc["seeds"]]
        if seeds:
            chosen = [int(x) for x in seeds.split(",") if x.strip()]
        elif episodes and episodes < len(all_seeds):
            draw = draw_seed if draw_seed >= 0 else secrets.randbits(32)
            chosen = draw_seeds(all_seeds, episodes, draw)
            console.print(f"replaying {len(chosen)} of {len(all_seeds)} seeds (draw seed {draw}): {chosen}")
        else:
            chosen = all_seeds
        where = [*checkpoint, common.OUT.checkpoints]
        with make_progress(console) as prog:
            task = prog.add_task(f"replay {doc['agent']['name']} on {doc['env']['id']}", total=len(chosen), status="")
            report = verify(doc, chosen, where, trust_code=trust_code,
                            on_episode=lambda s, same: prog.update(task, advance=1, status=f"{s}: "
                                                                   f"{'same' if same else 'DIFFERENT'}"))
        if not report.ok:
            console.print(f"[red]not verified:[/red] {len(report.mismatches)} of {len(chosen)} replayed episodes differ")
            for s, diff in report.mismatches.items():
                console.print(f"  seed {s}: " + ", ".join(f"{k} recorded {a!r}, re-run {b!r}" for k, (a, b) in diff.items()))
            raise typer.Exit(1)
        commit = report.commit.get("git_commit") or "unknown commit"
        console.print(f"[green]replay:[/green] {len(chosen)} of {len(all_seeds)} episodes identical at {commit[:8]}"
                      + (" (dirty tree)" if report.commit.get("git_dirty") else ""))
        check = None
        if fresh:
            # OS entropy: nobody, the submitter included, knows these seeds before now
            rng = np.random.default_rng(secrets.randbits(128))
            with make_progress(console) as prog:
                task = prog.add_task(f"fresh seeds {doc['agent']['name']}", total=fresh, status="")
                check = fresh_check(doc, fresh, rng, where, trust_code=trust_code,
                                    on_episode=lambda s, ok: prog.update(task, advance=1,
                                                                         status=f"{s}: {'success' if ok else 'failure'}"))
            line = (f"{check.successes}/{fresh} on fresh seeds vs the entry's {check.entry_successes}/"
                    f"{check.entry_episodes} (Fisher's exact p = {check.p_value:.3g})")
            if not check.ok:
                console.print(f"[red]not verified:[/red] {line}: the entry's rate is not reproduced on seeds "
                              "it could not know")
                raise typer.Exit(1)
            console.print(f"[green]fresh:[/green] {line}")
    except (VerificationError, ValueError) as exc:
        fail(str(exc))
    if report.found_by in ("weights", "recipe"):
        console.print(f"checkpoint {report.checkpoint}: not the recorded file; "
                      + ("its weights are the recorded ones" if report.found_by == "weights" else
                         "trained from the entry's recipe (the entry records no weights hash)"))
    board = leaderboard_root(root, must_exist=False) if root else common.OUT.leaderboards
    try:
        marked = mark_verified(results, board, report, check)
    except MarkKept as exc:
        console.print(f"verified; {exc}")
        return
    if marked is not None:
        console.print(f"marked verified in {marked}, evidence under {board / 'verification'}; "
                      f"rendered {board / 'LEADERBOARD.md'} and {board / 'index.html'}")


@app.command("sweep")
def sweep_(spec: str = typer.Argument(..., help="a sweep spec (.toml or .json; see sweeps/ and tfp_bench/pipeline/sweep.py)"),
           backend: str = typer.Option("local", help="local (processes on this machine) | ray"),
           jobs: int = typer.Option(2, min=1, help="jobs side by side (local processes, or Ray CPUs when it starts "
                                    "Ray itself)"),
           address: str = typer.Option("", help="with --backend ray: an existing cluster's address (default: "
                                       "start Ray here with --jobs CPUs)"),
           baseline: str = typer.Option("reactive", help="agent the merged table compares against"),
           dry_run: bool = typer.Option(False, "--dry-run", help="print the jobs' commands and what is done; run "
                                        "nothing"),
           allow_dirty: bool = typer.Option(False, help="submit results evaluated from a modified tree (flagged)"),
           trust_code: bool = typer.Option(False, "--trust-code", help="allow agents named by modules from outside "
                                           "tfp-bench (the sweep imports and runs them)")
           ) -> None:
    """Run a sweep (agents x envs x training seeds x schedules x perturbations): each job
    collect -> train -> eval -> submit, resumable; then one merged comparison table."""
    try:
        s = load_spec(spec, trust_code=trust_code)
        if dry_run:
            collect, work = plan(s, allow_dirty, str(common.OUT.base))
            for job in collect + work:
                state = ("to run" if collect_needed(job, s, str(common.OUT.base)) else "cached") if not job.results else (
                    "done" if job.done() else "to run")
                console.print(f"{escape(job.name)} ({state})")
                for cmd in job.commands:
                    console.print("  tfp-bench " + escape(" ".join(cmd)), soft_wrap=True)
            return
        results, failed = run_sweep(s, backend, jobs, address or None, str(common.OUT.base), allow_dirty,
                                    report=lambda m: console.print(escape(m)))
        if results:
            print(merged_tables(results, baseline))
    except SweepStopped as stopped:
        console.print(f"[yellow]{escape(str(stopped))}[/yellow]")
        for label, names in (("finished", stopped.finished), ("ended while running", stopped.running),
                             ("never started", stopped.queued)):
            if names:
                console.print(f"  {label}: {escape(', '.join(names))}")
        raise typer.Exit(130) from None
    except ValueError as exc:
        fail(str(exc))
    if failed:
        console.print(f"[red]{len(failed)} job(s) failed:[/red] {escape(', '.join(failed))}; their logs are in "
                      f"{common.OUT.runs / 'sweep-logs'}; run the same sweep again to retry them")
        raise typer.Exit(1)
