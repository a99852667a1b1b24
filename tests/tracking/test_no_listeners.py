"""No local peer can talk to an mcq process: the attack on a sweep's tracking socket, replayed.

A sweep once forked a tracking server on an abstract Unix socket that unpickled whatever
arrived. This test starts a real sweep and a real single run, finds every listening Unix or
TCP socket their processes hold (as ``ss -xlp`` would), and from user ``nobody`` connects to
each and sends a pickle whose ``__reduce__`` would create a file. Nothing may listen, and the
file must not exist.
"""

from __future__ import annotations

import os
import pickle
import pwd
import shutil
import subprocess
import time
from pathlib import Path

import pytest
from lifecycle_support import LONG_RUN, copy_store, session_processes, start, stop, wait_for

pytestmark = pytest.mark.slow

ATTACKER_PYTHON = shutil.which("python3", path="/usr/bin:/bin")
"""An interpreter another user may run (a venv under /root is not one)."""
LISTENING = "0A"  # TCP_LISTEN in /proc/net/tcp; a Unix socket with __SO_ACCEPTCON (0x10000) in its flags


class _Payload:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _socket_inodes(pids: list[int]) -> set[str]:
    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("socket:["):
                    inodes.add(target[len("socket:[") : -1])
        except OSError:
            continue
    return inodes


def _listeners(pids: list[int]) -> list[tuple[str, str]]:
    """(family, address) of every listening socket the processes hold."""
    inodes = _socket_inodes(pids)
    found = []
    for line in Path("/proc/net/unix").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[6] in inodes and int(fields[3], 16) & 0x10000 and len(fields) > 7:
            found.append(("unix", fields[7]))  # '@name' for the abstract namespace
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == LISTENING and fields[9] in inodes:
                found.append((table, fields[1]))
    return found


def _attack_as_nobody(family: str, address: str, marker: Path) -> None:
    """Connect from user nobody and send the pickle, as the reported attack did."""
    blob = pickle.dumps(_Payload(marker))
    nobody = pwd.getpwnam("nobody")
    code = (
        "import socket, struct, sys\n"
        f"family, address, blob = {family!r}, {address!r}, {blob!r}\n"
        "if family == 'unix':\n"
        "    s = socket.socket(socket.AF_UNIX)\n"
        "    s.connect(('\\0' + address[1:]) if address.startswith('@') else address)\n"
        "else:\n"
        "    host, port = address.split(':')\n"
        "    s = socket.create_connection(('127.0.0.1', int(port, 16)), timeout=2)\n"
        "s.sendall(struct.pack('!i', len(blob)) + blob)\n"
        "s.close()\n"
    )
    subprocess.run(
        [ATTACKER_PYTHON, "-c", code],
        user=nobody.pw_uid,
        group=nobody.pw_gid,
        capture_output=True,
        timeout=30,
    )


@pytest.mark.skipif(os.geteuid() != 0 or ATTACKER_PYTHON is None, reason="acts as nobody: needs root")
@pytest.mark.parametrize("sweep", [True, False], ids=["sweep", "single-run"])
def test_no_mcq_process_listens_for_another_user(tmp_path, mlflow_template, sweep):
    marker = tmp_path / "pwned"
    os.chmod(tmp_path, 0o777)  # nobody could write the marker, were the pickle ever loaded
    copy_store(mlflow_template, tmp_path)
    args = ["engine=gym", *LONG_RUN, f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}"]
    proc = start(tmp_path, *(["-m", "run.seed=0,1,2,3", *args] if sweep else args))
    try:
        # the command and its workers are up and training (every run created)
        want = 2 if sweep else 1
        wait_for(lambda: len(session_processes(proc.pid)) >= want, proc=proc)
        time.sleep(3)  # past start-up: any server would be listening by now
        pids = session_processes(proc.pid)
        assert proc.poll() is None and pids
        listeners = _listeners(pids)
        for family, address in listeners:
            _attack_as_nobody(family, address, marker)
        time.sleep(0.5)
        assert not marker.exists()
        assert listeners == []
    finally:
        stop(proc)
    assert not marker.exists()
