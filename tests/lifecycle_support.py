"""Helpers of the lifecycle tests: real ``python -m mcq`` processes in their own process group,
and a store's run statuses read straight from its SQLite file."""

from __future__ import annotations

import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

LONG_RUN = (
    "modality=fm3",
    "discretizer.bins=25",
    "run.max_episodes=3000000",
    "run.wins_to_solve=100000000",
    "tracking.figures=false",
)
"""Trains for tens of seconds on the fast engine: never solves, 3 million episodes."""


def env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}


def command(cwd: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m mcq args`` run to its end, its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "mcq", *args], cwd=cwd, capture_output=True, text=True, env=env(), timeout=timeout
    )


def start(cwd: Path, *args: str, module: str = "mcq", extra_env: dict[str, str] | None = None) -> subprocess.Popen:
    """``python -m <module> args`` as the leader of a new process group, as a shell starts a job
    (``extra_env``: variables set for it on top of this process's environment)."""
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**env(), **(extra_env or {})},
        start_new_session=True,
    )


def signal_and_wait(proc: subprocess.Popen, signum: int, timeout: float = 60) -> tuple[str, str]:
    """Signal the process group and wait for the process to end; returns its stdout and stderr.

    ``timeout`` is generous: it bounds a hang (``subprocess.TimeoutExpired`` fails the test) and
    is no timing; no test asserts how long something took (timings are ``python -m mcq.bench``'s).
    """
    os.killpg(proc.pid, signum)
    try:
        return proc.communicate(timeout=timeout)
    finally:
        stop(proc)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()


def runs(db: Path) -> list[tuple[str, str]]:
    """(run id, status) of every run, read-only from the file (never creates or migrates it)."""
    if not db.exists():
        return []
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as con:
            return list(con.execute("SELECT run_uuid, status FROM runs ORDER BY start_time"))
    except sqlite3.Error:
        return []


def metric_count(db: Path, key: str) -> int:
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as con:
            return con.execute("SELECT count(*) FROM metrics WHERE key = ?", (key,)).fetchone()[0]
    except sqlite3.Error:
        return 0


def wait_for(condition, timeout: float = 120, poll: float = 0.05, proc: subprocess.Popen | None = None):
    """Poll ``condition()`` until it is truthy; fails when ``proc`` ends first or time runs out."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"process ended first (exit {proc.returncode}):\n{out}\n{err}")
        time.sleep(poll)
    raise AssertionError("timed out")


def copy_store(template: Path, folder: Path) -> Path:
    """A ready store in ``folder`` (a copy of a whole one: creating a store costs seconds)."""
    folder.mkdir(parents=True, exist_ok=True)
    db = folder / "mlflow.db"
    shutil.copyfile(template, db)
    return db


def catches_sigterm(pid: int) -> bool:
    """Whether the process has installed its SIGTERM handler (Linux: ``SigCgt`` in /proc)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except OSError:
        pass
    return False


def session_processes(sid: int) -> list[int]:
    """Live processes of session ``sid`` (a command started by :func:`start` leads its own):
    the command's forked children too, which outlive it only if something is wrong."""
    members = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            members.append(int(pid))
    return members
