"""A run's figures drawn by a forked process that imported matplotlib while this one imported MLflow.

A tracked run with figures spends, one after the other, about 2.5 CPU s importing MLflow and
its SQL store and about 0.9 s importing matplotlib, then draws its figures (about 1.3 s) from
the finished result. On two cores the second import can run beside the first: a
:class:`FigureWorker` forks before the run's tracker imports MLflow, imports
:mod:`mcq.figures` in the child, then waits for the result (pickled over a pipe), draws and
saves its PNGs into the folder it is given and answers. The figures are the ones the run
would draw itself: same code, same data, same files.

Only the first run of a process gains (later ones find matplotlib imported and draw in
place), and only where a fork is cheap and safe: POSIX, the main thread. The child ignores
Ctrl-C (its parent, reached by it too, ends the run and then the child), and dies with its
parent (Linux's parent-death signal) so that it never outlives it.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
from pathlib import Path

from mcq.parent_death import die_with_parent

__all__ = ["FigureWorker"]

_started: list[int] = []
"""Set once a process has started its one worker (a forked child inherits it: its runs draw in place)."""


class FigureWorker:
    """Started by :meth:`start` (or not: then :meth:`draw` returns False and the caller draws)."""

    def __init__(self) -> None:
        self.proc = None
        self.conn = None

    @classmethod
    def start(cls) -> FigureWorker:
        """A worker where it gains: the process's first run (later ones import matplotlib here and
        draw in place), matplotlib not imported yet, a fork possible, the main thread."""
        if _started or "matplotlib" in sys.modules or not hasattr(os, "fork"):
            return cls()  # nothing to import ahead, or no fork
        if threading.current_thread() is not threading.main_thread() or multiprocessing.current_process().daemon:
            return cls()  # signals reach the main thread only; a daemonic process may not have children
        _started.append(os.getpid())
        return cls.fork()

    @classmethod
    def fork(cls) -> FigureWorker:
        """A worker, unconditionally (POSIX)."""
        worker = cls()
        ctx = multiprocessing.get_context("fork")
        for stream in (sys.stdout, sys.stderr):  # else the child writes this process's buffered lines again
            stream.flush()
        worker.conn, theirs = ctx.Pipe()
        worker.proc = ctx.Process(target=_serve, args=(theirs, os.getpid()), daemon=True, name="mcq-figures")
        worker.proc.start()
        theirs.close()
        return worker

    def draw(self, result, folder: str | Path) -> bool:
        """The figures of ``result`` saved into ``folder``; False if there is no worker to draw them."""
        if self.proc is None:
            return False
        try:
            self.conn.send((result, str(folder)))
            kind, detail = self.conn.recv()
        except (EOFError, OSError) as exc:
            raise RuntimeError(f"the figure worker ended without drawing (exit code {self.proc.exitcode})") from exc
        finally:
            self.close()
        if kind != "done":
            raise RuntimeError(f"drawing the figures failed:\n{detail}")
        return True

    def close(self) -> None:
        """End the worker (at once: it holds nothing worth waiting for) and reap it."""
        if self.proc is None:
            return
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join()
        self.conn.close()
        self.proc = self.conn = None


def _serve(conn, parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if not die_with_parent(parent, signal.SIGKILL):
        return
    import traceback

    try:
        from mcq.figures import save_run_figures

        result, folder = conn.recv()
        save_run_figures(result, folder)
        conn.send(("done", None))
    except (EOFError, OSError):  # the run ended without figures
        pass
    except Exception:
        conn.send(("error", traceback.format_exc()))
