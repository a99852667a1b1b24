"""The fast engine as users meet it: engine choice, unsupported configs, progress, threads, tags."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest

import mcq.engines.fast_engine
from mcq.config.schema import settings_from_dict
from mcq.core.settings import ConfigError, Engine
from mcq.engines.training import train


def _fast(compose, *overrides):
    return settings_from_dict(compose("engine=fast", "tracking.enabled=false", *overrides))


def _same(a, b) -> bool:
    return (
        all(getattr(a, n).tobytes() == getattr(b, n).tobytes() for n in ("rewards", "lengths", "won", "epsilons"))
        and a.q_table.equals(b.q_table)
        and a.trajectories.equals(b.trajectories)
        and sorted(a.snapshots) == sorted(b.snapshots)
        and all(a.snapshots[k].equals(b.snapshots[k]) for k in a.snapshots)
    )


def test_fast_is_the_default_engine_and_gym_the_reference(compose):
    settings = settings_from_dict(compose("tracking.enabled=false", "run.max_episodes=3"))
    assert settings.engine == "fast" and train(settings).engine == "fast"
    assert train(dataclasses.replace(settings, engine=Engine.gym)).engine == "gym"


def test_auto_is_gone_and_its_refusal_names_the_engines(compose):
    """Both engines run every config, so 'auto' could never fall back; it is refused, not ignored."""
    with pytest.raises(ConfigError) as err:
        settings_from_dict(compose("engine=auto"))
    assert str(err.value) == "engine=auto is not allowed; allowed: fast, gym"


def test_bad_input_gives_the_same_error_on_either_engine(compose):
    for engine in ("gym", "fast"):
        with pytest.raises(ConfigError) as err:
            settings_from_dict(compose(f"engine={engine}", "agent.alpha=0"))
        assert str(err.value) == "agent.alpha=0 is not allowed; allowed: 0 < alpha <= 1"
    with pytest.raises(ConfigError, match="engine=turbo is not allowed; allowed: fast, gym"):
        settings_from_dict(compose("engine=turbo"))


def test_progress_chunks_do_not_change_the_run(compose, monkeypatch):
    overrides = (
        "run.max_episodes=700",
        "run.wins_to_solve=3",
        "agent.epsilon_decay=0.9",
        "run.snapshot_episodes=[10,400]",
    )
    plain = train(_fast(compose, *overrides))
    monkeypatch.setattr(mcq.engines.fast_engine, "CHUNK_STEPS", 7 * 200)  # 7 episodes of at most 200 steps
    seen = []
    chunked = train(_fast(compose, *overrides), progress=lambda p: seen.append(p.episode))
    assert _same(plain, chunked)
    assert seen == sorted(seen) and seen[-1] == chunked.episodes and len(seen) >= chunked.episodes // 7


def test_generators_are_passed_in_not_global(compose):
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    a = train(_fast(compose, "run.max_episodes=50", "agent.epsilon_decay=0.9"))
    assert np.array_equal(np.random.get_state()[1], before)
    b = train(_fast(compose, "run.max_episodes=50", "agent.epsilon_decay=0.9"))
    assert _same(a, b)


def test_two_threads_give_the_sequential_results(compose):
    settings = [
        _fast(compose, "modality=fm2", "discretizer.bins=25", "run.max_episodes=400", f"run.seed={s}") for s in (3, 4)
    ]
    sequential = [train(s) for s in settings]
    threaded = [None, None]

    def work(i):
        threaded[i] = train(settings[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(_same(x, y) for x, y in zip(sequential, threaded))


@pytest.mark.slow
def test_tracked_run_tags_the_engine_that_ran(compose, mlflow_uri):
    from mlflow.tracking import MlflowClient

    from mcq.tracking.tracked_run import tracked_run

    result, _, run_id = tracked_run(
        compose(f"tracking.uri={mlflow_uri}", "run.max_episodes=5"), show_progress=False, echo=lambda *_: None
    )
    run = MlflowClient(tracking_uri=mlflow_uri).get_run(run_id)
    assert result.engine == "fast" and run.data.tags["engine"] == "fast" and run.data.params["engine"] == "fast"


@pytest.mark.slow
def test_kernel_cache_is_dropped_when_a_core_module_changes(tmp_path):
    # numba re-checks only the cached function's own file; refresh_cache covers its callees.
    import os
    import subprocess
    import sys
    import textwrap

    (tmp_path / "dep.py").write_text("from numba import njit\n\n@njit(cache=True)\ndef f():\n    return 1\n")
    (tmp_path / "top.py").write_text(
        "from numba import njit\nfrom dep import f\n\n@njit(cache=True)\ndef g():\n    return f()\n"
    )
    probe = textwrap.dedent(
        """
        import sys
        import dep, top
        from mcq.core.kernel import refresh_cache
        if sys.argv[1] == "refresh":
            refresh_cache(top.g, (dep,))
        print(top.g())
        """
    )

    def run(mode):
        env = {**os.environ, "PYTHONPATH": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
        out = subprocess.run([sys.executable, "-c", probe, mode], cwd=tmp_path, env=env, capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    assert run("plain") == "1"
    (tmp_path / "dep.py").write_text("from numba import njit\n\n@njit(cache=True)\ndef f():\n    return 2\n")
    later = os.stat(tmp_path / "top.py").st_mtime + 1000  # surely after the cache was written
    os.utime(tmp_path / "dep.py", (later, later))
    assert run("plain") == "1"  # numba's own check keeps the stale caller
    assert run("refresh") == "2" and run("plain") == "2"
