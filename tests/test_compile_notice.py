"""The first run on a machine says that it compiles the kernel; a run from the cache does not."""

import os
import subprocess
import sys

import pytest

from mcq.compile_notice import MESSAGE


@pytest.mark.slow
def test_a_cold_cache_says_it_compiles_and_a_warm_one_is_quiet(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    args = [sys.executable, "-m", "mcq", "tracking.enabled=false", "run.max_episodes=3"]
    cold = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert cold.returncode == 0, cold.stderr
    assert MESSAGE in cold.stderr
    warm = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert warm.returncode == 0, warm.stderr
    assert MESSAGE not in warm.stderr
