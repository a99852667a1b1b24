"""A real ``mlflow server`` on a free loopback port, for the tests that read runs through one.

Starting the server costs 15-45 s on this machine (it imports MLflow and its web stack, then
checks the store's schema), so :func:`start` returns at once and :meth:`Server.ready` waits
for ``/health``: a test can write its runs while the server boots. The server runs without
MLflow's job runner (``MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false``), which mcq does not use
and which would start more processes beside it.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from dataclasses import dataclass
from pathlib import Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def answers(uri: str) -> bool:
    """Whether the server at ``uri`` says it is healthy."""
    try:
        with urllib.request.urlopen(f"{uri}/health", timeout=2) as r:
            return r.status == 200
    except OSError:
        return False


@dataclass
class Server:
    proc: subprocess.Popen
    uri: str
    log: Path

    def ready(self, timeout: float = 120) -> str:
        """Wait until the server answers; returns its URI (fails with its log if it died or stalled)."""
        deadline = time.monotonic() + timeout
        while not answers(self.uri):
            assert self.proc.poll() is None, self.log.read_text()
            assert time.monotonic() < deadline, f"no answer within {timeout} s\n{self.log.read_text()}"
            time.sleep(0.3)
        return self.uri

    def stop(self) -> None:
        """SIGTERM to the server's process group (its workers too), SIGKILL if it lingers."""
        if self.proc.poll() is not None:
            return
        os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def start(root: Path, backend_uri: str, artifacts: Path | None = None) -> Server:
    """``mlflow server`` on ``backend_uri`` (artifacts proxied to ``artifacts`` if given), booting."""
    port = free_port()
    cmd = [sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(port), "--workers", "1"]
    cmd += ["--backend-store-uri", backend_uri]
    if artifacts is not None:
        cmd += ["--artifacts-destination", str(artifacts)]
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env["MLFLOW_SERVER_ENABLE_JOB_EXECUTION"] = "false"
    log = root / f"mlflow-server-{port}.log"
    with open(log, "w") as out:  # the child keeps its own handle
        proc = subprocess.Popen(cmd, cwd=root, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    return Server(proc, f"http://127.0.0.1:{port}", log)
