"""A run's figures drawn by a forked worker: the same files as drawn in place; a worker never outlives its use."""

from __future__ import annotations

import os

import pytest

from mcq.cli import CONF_DIR
from mcq.config_check import compose_config
from mcq.figure_worker import FigureWorker
from mcq.figures import save_run_figures
from mcq.settings import settings_from_dict
from mcq.training import train


@pytest.fixture(scope="module")
def result():
    cfg = compose_config(CONF_DIR, "config", ["tracking.enabled=false", "run.max_episodes=40"])
    return train(settings_from_dict(cfg))


@pytest.mark.slow  # five figures drawn twice
def test_a_worker_draws_the_files_this_process_would(result, tmp_path):
    (tmp_path / "here").mkdir()
    (tmp_path / "there").mkdir()
    save_run_figures(result, tmp_path / "here")
    worker = FigureWorker.fork()
    pid = worker.proc.pid
    assert worker.draw(result, tmp_path / "there")
    here = {p.name: p.read_bytes() for p in (tmp_path / "here").iterdir()}
    assert here == {p.name: p.read_bytes() for p in (tmp_path / "there").iterdir()} and len(here) == 5
    assert worker.proc is None  # reaped once it has drawn
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_a_worker_not_needed_is_ended_and_one_not_started_draws_nothing(tmp_path):
    worker = FigureWorker.fork()
    proc = worker.proc
    worker.close()
    assert not proc.is_alive() and proc.exitcode is not None
    assert FigureWorker().draw(None, tmp_path) is False
    assert FigureWorker.start().proc is None  # matplotlib is imported here: nothing to import ahead
