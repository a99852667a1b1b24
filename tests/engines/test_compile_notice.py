"""The first run on a machine says that it compiles the kernel; a run from the cache does not."""

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from mcq.engines.compile_notice import MESSAGE

ARGS = [sys.executable, "-m", "mcq", "tracking.enabled=false", "run.max_episodes=3"]


@pytest.mark.slow
def test_a_cold_cache_says_it_compiles_at_once(tmp_path):
    """The notice is printed before the compile starts, so the run is stopped once it has said so
    (compiling the whole kernel takes 10-20 s of CPU, and the cached runs below prove it works)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    proc = subprocess.Popen(ARGS, cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True)
    # A bound on a hang, not a timing: a run that stalls without a word is killed, its stderr ends
    # and the assertions below fail, rather than the loop waiting for a line for ever.
    watchdog = threading.Timer(300, proc.kill)
    watchdog.start()
    try:
        said = []
        for line in proc.stderr:
            said.append(line)
            if MESSAGE in line:
                break
        assert any(MESSAGE in line for line in said), "".join(said)
        assert proc.poll() is None, "the notice came after the compile, not while it ran"
    finally:
        watchdog.cancel()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)


@pytest.mark.slow
def test_a_run_from_the_cache_is_quiet(tmp_path, compose):
    from mcq.config.schema import settings_from_dict
    from mcq.engines.training import train

    # The same run in this process first: it fills numba's cache (the one this process and the
    # child below both use) if no earlier run did.
    train(settings_from_dict(compose(*ARGS[3:])))
    warm = subprocess.run(ARGS, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert warm.returncode == 0, warm.stderr
    assert MESSAGE not in warm.stderr


def test_a_first_call_says_it_compiles_after_seconds_of_cpu_not_of_waiting(monkeypatch):
    """The second sign: a call that has used AFTER_SECONDS of CPU (compiling), not one that waited
    that long for a busy machine's cores (here: sleeping, which uses none)."""
    import io
    import types

    from mcq.engines import compile_notice as notice

    monkeypatch.setattr(notice, "AFTER_SECONDS", 0.3)
    monkeypatch.setattr(notice, "POLL_SECONDS", 0.05)
    uncached = types.SimpleNamespace(overloads={})  # no cache to look at: only the clock tells
    waited = io.StringIO()
    with notice.compile_notice(uncached, waited):
        time.sleep(0.8)
    assert waited.getvalue() == ""
    busy = io.StringIO()
    with notice.compile_notice(uncached, busy):
        end = time.thread_time() + 0.8
        while time.thread_time() < end:
            pass
        time.sleep(0.2)  # the watcher's next look
    assert busy.getvalue() == MESSAGE + "\n"
