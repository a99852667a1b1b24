"""What a user waits for around training: whole ``python -m mcq`` processes, timed.

The fast engine trains the default run in hundredths of a second; the process around it
(Python, Hydra, MLflow, figures) is what a user waits for, so these numbers are whole-process
wall times of real commands in a fresh folder with a real SQLite store, and their ratios to
one untracked run measured in the same session. The CPU time of each command (user + system,
its child processes included) is printed beside it: on a shared machine the wall time also
counts waiting for a core, the CPU time does not.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Timing", "time_command", "tracking_section", "experiments_section", "EXPERIMENTS"]

EXPERIMENTS = ("exp1", "exp2", "exp3")
"""The paper's experiments (``conf/experiment/``), timed by ``--experiments``."""

_SWEEP_JOBS = 100
"""Jobs of the FM0 sweep whose tracking cost per job is measured (enough to spread the start-up)."""


@dataclass(frozen=True)
class Timing:
    wall: float
    cpu: float
    load: float
    """The 1-minute load average when the command started."""


def _load() -> float:
    return os.getloadavg()[0]


def time_command(args: list[str], cwd: Path) -> Timing:
    """Wall and CPU seconds of ``python -m mcq <args>`` run in ``cwd``; raises when it fails."""
    load = _load()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "mcq", *args], cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise RuntimeError(f"python -m mcq {' '.join(args)} exited {out.returncode}:\n{out.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return Timing(wall, cpu, load)


def _median(timings: list[Timing]) -> Timing:
    return Timing(*(statistics.median(getattr(t, k) for t in timings) for k in ("wall", "cpu", "load")))


def _line(label: str, t: Timing, base: Timing | None = None) -> str:
    ratio = "" if base is None else f"  {t.wall / base.wall:5.1f}x wall, {t.cpu / base.cpu:5.1f}x CPU"
    return f"  {label:44s} {t.wall:7.2f} s wall {t.cpu:7.2f} s CPU  (load {t.load:.1f}){ratio}"


def tracking_section(repeats: int, quick: bool, echo=print) -> dict[str, Timing]:
    """What tracking adds: to one run (seconds), and to each job of a sweep (milliseconds)."""
    jobs = 4 if quick else _SWEEP_JOBS
    sweep = ["-m", f"run.seed=range(0,{jobs})"]
    with tempfile.TemporaryDirectory(prefix="mcq-bench-tracking-") as tmp:
        root = Path(tmp)
        time_command(["tracking.enabled=false"], root)  # warm the kernel's cache and the page cache
        untracked = _median([time_command(["tracking.enabled=false"], root) for _ in range(repeats)])
        (root / "fresh").mkdir()
        first = time_command([], root / "fresh")
        tracked = _median([time_command([], root) for _ in range(repeats)])
        # the sweeps log into the store the tracked runs used, as a user's next sweep does
        plain = time_command([*sweep, "tracking.enabled=false"], root)
        nofig = time_command([*sweep, "tracking.figures=false"], root)
        fig = time_command(sweep, root)
    echo(f"whole processes of python -m mcq (medians of {repeats} for single runs):")
    echo(_line("untracked default run", untracked))
    echo(_line("tracked default run, into an existing store", tracked, untracked))
    echo(f"    tracking adds {tracked.wall - untracked.wall:.2f} s wall to a run")
    echo(_line("tracked default run, creating the store", first, untracked))
    echo(_line(f"{jobs}-job FM0 sweep, untracked", plain))
    for label, t in ((f"{jobs}-job FM0 sweep, tracked, figures off", nofig), ("  the same, figures on", fig)):
        echo(_line(label, t, plain))
        echo(f"    tracking adds {1000 * (t.wall - plain.wall) / jobs:.0f} ms wall a job")
    echo("  targets: a tracked run <= 4 s over the untracked one; a sweep's tracking <= 60 ms a job (figures off)")
    return {
        "untracked": untracked,
        "tracked": tracked,
        "fresh": first,
        "sweep": plain,
        "sweep_nofig": nofig,
        "sweep_fig": fig,
    }


def experiments_section(quick: bool, extra: list[str] | None = None, echo=print) -> dict[str, Timing]:
    """The paper's experiments at their default seeds (one seed and 20 episodes with ``quick``)."""
    extra = list(extra or []) + (["seeds=1", "run.max_episodes=20"] if quick else [])
    timings = {}
    with tempfile.TemporaryDirectory(prefix="mcq-bench-experiments-") as tmp:
        for name in EXPERIMENTS:
            timings[name] = time_command(["-m", f"+experiment={name}", *extra], Path(tmp))
    shown = " ".join(extra)
    echo(f"the paper's experiments, python -m mcq -m +experiment=<name>{' ' + shown if shown else ''} (one store):")
    for name, t in timings.items():
        echo(_line(name, t))
    total = Timing(sum(t.wall for t in timings.values()), sum(t.cpu for t in timings.values()), _load())
    echo(_line("all three", total))
    echo("  target: all three at 20 seeds in at most 90 s of wall time on 2 cores")
    return timings
