"""The benchmark command runs and prints every measurement (numbers are not asserted)."""

import pytest

from mcq.bench.command import main

pytestmark = pytest.mark.slow  # starts fresh processes to time the kernel's start


def test_quick_benchmark_prints_every_section(capsys):
    assert main(["--quick"]) == 0
    out = capsys.readouterr().out
    for text in (
        "FM0, 10 bins, dense",
        "FM3, 25 bins, sparse",
        "gym steps/s",
        "fast steps/s",
        "warm cache",
        "two threads",
        "peak RSS",
    ):
        assert text in out


def test_config_check_benchmark_prints_the_sweep_it_checked(capsys):
    assert main(["--config-check", "--quick"]) == 0
    out = capsys.readouterr().out
    assert "exp3: 240 combinations" in out
    assert "240 checked in" in out and "s of CPU" in out
