"""A Hydra launcher that runs a sweep's jobs in worker processes forked from the launching one.

Hydra's joblib launcher starts its workers through loky, which executes a fresh interpreter
per worker: each pays Python, Hydra, numba's kernel and MLflow again (about 5 CPU s), and
every job ships its config and Hydra's context through cloudpickle. For mcq's sub-second jobs
that made sweeps slower than running them one after the other. This launcher warms the
launching process once (``warm_up``, given the first job's config: the compiled kernel,
MLflow's modules, the composition cache), then forks ``n_jobs`` workers that inherit it all
and take the jobs one at a time over a pipe (an index and its overrides in, Hydra's
``JobReturn`` out). Each worker opens its own MLflow client at its first run and keeps it.
Without ``warm_up`` the first job runs in the launching process before the workers fork. Each
job runs as Hydra's basic launcher runs it (``load_sweep_config`` then ``run_job``), so
callbacks, output folders and results are the same.

Python's pools do not fit: a worker killed outright leaves ``multiprocessing.Pool`` waiting
for its task forever, and breaks a ``ProcessPoolExecutor`` whole, killing the other workers'
runs. Here a dead worker fails its one job, and another takes its place.

Signals: a worker's job is a RunTracker run like any other, ended KILLED on Ctrl-C or SIGTERM
(Ctrl-C reaches every worker, being sent to the terminal's process group). When the launching
process is interrupted it hands its signal to every worker that has not reported within
:data:`GRACE_SECONDS`, waits for them, and raises with the ids of the runs they ended in
``killed_runs``. A worker whose launching process died outright finishes its job and ends at
its next read. Fork is POSIX-only; elsewhere the jobs run one after the other.

No ``from __future__ import annotations``: Hydra executes plugin modules outside
``sys.modules``, where dataclasses cannot resolve string annotations.
"""

import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn, JobStatus, configure_log, run_job, setup_globals
from hydra.plugins.launcher import Launcher
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, open_dict

from mcq.processes import signals

GRACE_SECONDS = 0.5
"""How long an interrupted launcher waits for its workers to report before passing its signal on."""
STOP_SECONDS = 60.0
"""How long it then waits for them to end their runs before killing them (the next command marks those KILLED)."""


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class ForkedLauncher(Launcher):
    """Configured as ``hydra/launcher=forked`` (``n_jobs``: workers, -1 for one per core)."""

    def __init__(self, n_jobs: int = -1, warm_up: str | None = None) -> None:
        self.n_jobs, self.warm_up = n_jobs, warm_up
        self.config: DictConfig | None = None
        self.hydra_context: HydraContext | None = None
        self.task_function: TaskFunction | None = None

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig) -> None:
        self.config, self.hydra_context, self.task_function = config, hydra_context, task_function

    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        setup_globals()
        assert self.config is not None
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        Path(str(self.config.hydra.sweep.dir)).mkdir(parents=True, exist_ok=True)
        jobs = [(initial_job_idx + i, list(o)) for i, o in enumerate(job_overrides)]
        n = cores() if self.n_jobs < 1 else self.n_jobs
        if not jobs:
            return []
        results, rest = {}, jobs
        if self.warm_up is not None and min(n, len(jobs)) >= 2 and hasattr(os, "fork"):
            self._warm(jobs[0][1])
        else:  # the first job warms this process for the workers it forks
            results, rest = {jobs[0][0]: self.run_one(*jobs[0])}, jobs[1:]
        workers = min(n, len(rest))
        if workers < 2 or not hasattr(os, "fork"):
            results.update({idx: self.run_one(idx, overrides) for idx, overrides in rest})
        else:
            results.update(_Pool(self, workers).run(rest))
        return [results[idx] for idx, _ in jobs]

    def _warm(self, overrides: list[str]) -> None:
        """Compose the first job (filling the composition cache) and hand its task config to ``warm_up``."""
        from hydra.utils import get_method
        from omegaconf import read_write

        assert self.hydra_context is not None and self.config is not None and self.warm_up is not None
        cfg = self.hydra_context.config_loader.load_sweep_config(self.config, list(overrides))
        with read_write(cfg), open_dict(cfg):
            del cfg["hydra"]  # what a job's task function gets
        try:
            get_method(self.warm_up)(cfg)
        except Exception:  # the jobs themselves say what fails
            pass

    def run_one(self, idx: int, overrides: list[str]) -> JobReturn:
        """One job, as Hydra's basic launcher runs it."""
        assert self.hydra_context is not None and self.config is not None and self.task_function is not None
        sweep_config = self.hydra_context.config_loader.load_sweep_config(self.config, list(overrides))
        with open_dict(sweep_config):
            sweep_config.hydra.job.id = idx
            sweep_config.hydra.job.num = idx
        ret = run_job(
            hydra_context=self.hydra_context,
            task_function=self.task_function,
            config=sweep_config,
            job_dir_key="hydra.sweep.dir",
            job_subdir_key="hydra.sweep.subdir",
        )
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        return ret


class _Pool:
    """``n`` forked workers, each given the next job when it returns one."""

    def __init__(self, launcher: ForkedLauncher, n: int) -> None:
        self.launcher, self.n = launcher, n
        self.ctx = multiprocessing.get_context("fork")
        self.conns: dict[Any, Any] = {}  # connection -> (process, job index it runs, or None)
        self.killed: list[str] = []

    def _fork(self) -> Any:
        for stream in (sys.stdout, sys.stderr):  # else a child writes the parent's buffered lines again
            stream.flush()
        ours, theirs = self.ctx.Pipe()
        proc = self.ctx.Process(target=_serve, args=(self.launcher, theirs, os.getpid()), daemon=True)
        signals.start(proc)  # no signal in the child before its try (it takes them there)
        theirs.close()
        self.conns[ours] = (proc, None)
        return ours

    def _give(self, conn, pending: list) -> None:
        proc, _ = self.conns[conn]
        if pending:
            idx, overrides = pending.pop(0)
            self.conns[conn] = (proc, (idx, overrides))
            conn.send((idx, overrides))
        else:
            conn.send(None)
            self.conns.pop(conn)
            conn.close()
            proc.join()

    def run(self, jobs: list) -> dict[int, JobReturn]:
        pending, results = list(jobs), {}
        stopped = None
        try:
            for _ in range(self.n):
                self._give(self._fork(), pending)
            while self.conns:
                for conn in multiprocessing.connection.wait(list(self.conns)):
                    proc, job = self.conns[conn]
                    try:
                        kind, payload = conn.recv()
                    except EOFError:  # the worker died (killed, out of memory): its job failed
                        self.conns.pop(conn)
                        proc.join()
                        if job is not None:
                            results[job[0]] = _died(job, proc.exitcode)
                        if pending and stopped is None:
                            self._give(self._fork(), pending)
                        continue
                    if kind == "interrupted":  # the worker's runs are ended; so is the sweep
                        raise _interrupt(*payload)
                    if kind == "exit":  # bad input or a store that failed: the sweep stops there
                        stopped = payload if stopped is None else stopped  # the first is said
                        pending.clear()
                        self.conns.pop(conn)
                        proc.join()
                        continue
                    results[job[0]] = payload
                    self._give(conn, pending)
        except KeyboardInterrupt as exc:
            self._stop(exc)
            exc.killed_runs = [*getattr(exc, "killed_runs", []), *self.killed]
            raise
        if stopped is not None:
            raise stopped  # the SystemExit of the first worker that stopped (mcq.config.errors.JobFailure: its line)
        return results

    def _stop(self, exc: BaseException) -> None:
        """Let every worker end its run: those not reporting within the grace get the signal.

        Further signals are ignored meanwhile: the sweep is already stopping, and the ids of
        the runs the workers ended must reach the exception that leaves.
        """
        from mcq.processes.signals import HANDLED, signal_number

        previous = {s: signal.signal(s, signal.SIG_IGN) for s in HANDLED}
        try:
            for timeout, then in ((GRACE_SECONDS, signal_number(exc)), (STOP_SECONDS, signal.SIGKILL)):
                deadline = time.monotonic() + timeout
                while self.conns and (left := deadline - time.monotonic()) > 0:
                    for conn in multiprocessing.connection.wait(list(self.conns), left):
                        try:
                            kind, payload = conn.recv()
                            if kind == "interrupted":
                                self.killed += payload[1]
                        except EOFError:
                            pass
                        proc, _ = self.conns.pop(conn)
                        conn.close()  # a worker that has just finished a job stops waiting for the next
                        proc.join()
                for proc, _ in self.conns.values():  # killed: its run stays RUNNING until the next command ends it
                    os.kill(proc.pid, then)
            for proc, _ in self.conns.values():
                proc.join()
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)


def _interrupt(signum: int, killed: list[str]) -> KeyboardInterrupt:
    from mcq.processes.signals import Terminated

    exc = KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)
    exc.killed_runs = list(killed)
    return exc


def _failed(overrides, exc: BaseException) -> JobReturn:
    ret = JobReturn(overrides=list(overrides), status=JobStatus.FAILED)
    ret.return_value = exc
    return ret


def _died(job, exitcode) -> JobReturn:
    return _failed(job[1], RuntimeError(f"the worker running job {job[0]} ended with exit code {exitcode}"))


def _serve(launcher: ForkedLauncher, conn, parent: int) -> None:
    """A worker: run the jobs it is sent until told to stop (``None``) or interrupted."""
    from mcq.processes.signals import deferred, signal_number

    try:
        signals.take_held()
        while (job := conn.recv()) is not None:
            try:
                ret = launcher.run_one(*job)
            except SystemExit as exc:
                conn.send(("exit", exc))
                return
            except Exception as exc:  # outside the task (its output folder, Hydra's set-up): the job failed
                ret = _failed(job[1], exc)
            finally:
                for stream in (sys.stdout, sys.stderr):
                    stream.flush()
            conn.send(("done", _picklable(ret)))
    except KeyboardInterrupt as exc:
        for s in (signal.SIGINT, signal.SIGTERM):  # the launcher's own signal may follow the terminal's
            signal.signal(s, signal.SIG_IGN)
        killed = []
        e: BaseException | None = exc
        while e is not None:  # a second signal while the run was ending raises anew; its ids are on the first
            killed += getattr(e, "killed_runs", [])
            e = e.__context__
        with deferred():
            try:
                conn.send(("interrupted", (signal_number(exc), killed)))
            except OSError:  # the launching process is gone
                pass
    except (EOFError, OSError):  # the launching process is gone
        pass
    finally:
        from mcq.tracking.store import release

        release()  # the worker ends by os._exit, without exit handlers


def _picklable(ret: JobReturn) -> JobReturn:
    """``ret`` without its two configs, its failure replaced by a plain RuntimeError when that does not pickle.

    The job's callbacks have seen the configs in the worker; the launching process only reads
    each job's status and value (the sweeper raises a failed job's error), and pickling the
    two configs cost about as much as the job's tracking.
    """
    import pickle

    ret.cfg = ret.hydra_cfg = None
    if ret.status == JobStatus.FAILED:
        try:
            pickle.dumps(ret._return_value)
        except Exception:
            exc = ret._return_value
            ret._return_value = RuntimeError(f"{type(exc).__name__}: {exc}")
    return ret
