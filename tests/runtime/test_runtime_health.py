"""The container healthcheck command against a live service, a wrong name and no router."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from bus import ServiceBase
from bus.router import free_tcp_endpoint

REPO = Path(__file__).resolve().parents[2]


class Healthy(ServiceBase):
    name = "healthy"
    spec_from_bus = False


def _health(name: str, endpoint: str, timeout_s: str = "1") -> subprocess.CompletedProcess[str]:
    env = {
        **os.environ,
        "PYTHONPATH": str(REPO),
        "RMAE_ROBOT": "toy",
        "RMAE_ZENOH_CONNECT": endpoint,
    }
    return subprocess.run(
        [sys.executable, "-m", "bus.health", name, "--timeout", timeout_s],
        env=env,
        capture_output=True,
        text=True,
        timeout=30,
    )


def test_health_command(make_settings, endpoint) -> None:
    with Healthy(make_settings()):
        assert _health("healthy", endpoint).returncode == 0
        wrong = _health("other", endpoint)
        assert wrong.returncode == 1 and "no reply" in wrong.stderr
    nobody = _health("healthy", free_tcp_endpoint(), "0.5")
    assert nobody.returncode == 1 and "no router" in nobody.stderr
