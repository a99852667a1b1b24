"""Figures drawn on a process's reused layouts against the same figures drawn on new ones, pixel for pixel.

The runs differ in what a layout must forget between them: solved and not, a legend or none,
the epsilon floor reached or not, two or three channels or one, one or two Q-table rows, one,
two or three trajectory panels. They are drawn one after another through the same layouts,
the first one again at the end.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from mcq.config.schema import settings_from_dict
from mcq.engines.training import train
from mcq.plots.run_figures import PNG_OPTIONS, run_figures, save_run_figures


def _run(*overrides):
    from mcq.commands.run import CONF_DIR
    from mcq.config.check import compose_config

    cfg = compose_config(CONF_DIR, "config", ["tracking.enabled=false", *overrides])
    return train(settings_from_dict(cfg))


@pytest.fixture(scope="module")
def results():
    return [
        _run("run.max_episodes=230", "run.record_every=5", "run.snapshot_episodes=[50]", "eval.every=50"),
        _run("modality=fm3", "run.max_episodes=120", "agent.epsilon_min=0.01", "agent.epsilon_decay=0.99"),
        _run("modality=fm4", "run.max_episodes=40", "run.record_every=25", "eval.every=20"),
        _run("modality.channels=[x,dv]", "run.max_episodes=60", "run.record_every=30", "run.snapshot_episodes=[10,20]"),
    ]


def _pixels(png) -> np.ndarray:
    return np.asarray(Image.open(png).convert("RGBA"))


@pytest.mark.slow
def test_a_reused_layout_draws_what_a_new_one_draws(results, tmp_path):
    for n, result in enumerate([*results, results[0]]):
        folder = tmp_path / str(n)
        folder.mkdir()
        save_run_figures(result, folder)
        fresh = run_figures(result)
        assert sorted(p.name for p in folder.iterdir()) == sorted(fresh)
        for name, fig in fresh.items():
            buffer = io.BytesIO()
            fig.savefig(buffer, format="png", pil_kwargs=PNG_OPTIONS)
            reused, new = _pixels(folder / name), _pixels(buffer)
            assert reused.shape == new.shape, (n, name)
            differ = np.any(reused != new, axis=-1)
            assert not differ.any(), f"run {n}, {name}: {differ.sum()} pixels differ"
