"""The leaderboard's commands: submit, render, compare, verify by re-running."""

from __future__ import annotations

import secrets

import typer
from rich.markup import escape

from tfp_bench.board.compare import comparison_table, load_results, pooled_table
from tfp_bench.board.failure_table import failure_table
from tfp_bench.board.leaderboard import SubmissionError, render, submit
from tfp_bench.board.replay import VerificationError, draw_seeds, load_document, mark_verified, verify
from tfp_bench.cli.progress import make_progress
from tfp_bench.pipeline.sweep import collect_needed, load_spec, merged_tables, plan, run_sweep

from . import common
from .common import app, console, fail, leaderboard_root


@app.command("leaderboard")
def leaderboard_(root: str = typer.Option("", help="leaderboard folder (default ./leaderboards)")) -> None:
    """Render LEADERBOARD.md and index.html of a leaderboard folder from its entries, and the
    results table of the README.md beside the folder (only between its results markers)."""
    md_path, html_path = render(leaderboard_root(root, must_exist=True))
    console.print(f"rendered {md_path} and {html_path}")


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
            episodes: int = typer.Option(5, min=1, help="how many of the file's seeds to re-run"),
            seeds: str = typer.Option("", help="comma-separated seeds to re-run instead of a random draw"),
            draw_seed: int = typer.Option(-1, help="seed of the random draw of seeds (default: fresh, printed)"),
            checkpoint: list[str] = typer.Option([], help="checkpoint file or folder to search by sha256, "
                                                 "then by weights or recipe (repeatable; ./checkpoints is always "
                                                 "searched)"),
            root: str = typer.Option("", help="leaderboard folder whose verified marks to update "
                                     "(default ./leaderboards, when the file is one of its entries)")) -> None:
    """Re-run seeds of a results file with its agent and checkpoint; exit 1 if any episode differs."""
    try:
        doc = load_document(results)
        if seeds:
            chosen = [int(x) for x in seeds.split(",") if x.strip()]
        else:
            draw = draw_seed if draw_seed >= 0 else secrets.randbits(32)
            chosen = draw_seeds([int(x) for x in doc["seeds"]], episodes, draw)
            console.print(f"re-running {len(chosen)} of {len(doc['seeds'])} seeds (draw seed {draw}): {chosen}")
        with make_progress(console) as prog:
            task = prog.add_task(f"verify {doc['agent']['name']} on {doc['env']['id']}", total=len(chosen), status="")
            report = verify(doc, chosen, [*checkpoint, common.OUT.checkpoints],
                            on_episode=lambda s, same: prog.update(task, advance=1, status=f"{s}: "
                                                                   f"{'same' if same else 'DIFFERENT'}"))
    except (VerificationError, ValueError) as exc:
        fail(str(exc))
    if not report.ok:
        console.print(f"[red]not verified:[/red] {len(report.mismatches)} of {len(chosen)} episodes differ")
        for s, diff in report.mismatches.items():
            console.print(f"  seed {s}: " + ", ".join(f"{k} recorded {a!r}, re-run {b!r}" for k, (a, b) in diff.items()))
        raise typer.Exit(1)
    if report.found_by in ("weights", "recipe"):
        console.print(f"checkpoint {report.checkpoint}: not the recorded file; "
                      + ("its weights are the recorded ones" if report.found_by == "weights" else
                         "trained from the entry's recipe (the entry records no weights hash)"))
    commit = report.commit.get("git_commit") or "unknown commit"
    console.print(f"[green]verified:[/green] {len(chosen)} of {len(chosen)} episodes identical at {commit[:8]}"
                  + (" (dirty tree)" if report.commit.get("git_dirty") else ""))
    board = leaderboard_root(root, must_exist=False) if root else common.OUT.leaderboards
    marked = mark_verified(results, board, report)
    if marked is not None:
        console.print(f"marked verified in {marked}; rendered {board / 'LEADERBOARD.md'} and {board / 'index.html'}")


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
           allow_dirty: bool = typer.Option(False, help="submit results evaluated from a modified tree (flagged)")
           ) -> None:
    """Run a sweep (agents x envs x training seeds x schedules x perturbations): each job
    collect -> train -> eval -> submit, resumable; then one merged comparison table."""
    try:
        s = load_spec(spec)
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
    except ValueError as exc:
        fail(str(exc))
    if failed:
        console.print(f"[red]{len(failed)} job(s) failed:[/red] {escape(', '.join(failed))}; their logs are in "
                      f"{common.OUT.runs / 'sweep-logs'}; run the same sweep again to retry them")
        raise typer.Exit(1)
