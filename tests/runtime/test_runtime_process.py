"""Real entry points as processes: the Python router and a service stop cleanly on SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import zenoh

from bus import build_config, request
from bus.router import free_tcp_endpoint
from schemas import keys
from schemas import messages as m

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}

SERVICE = textwrap.dedent("""
    import sys
    from bus import ServiceBase, ServiceSettings
    class Echo(ServiceBase):
        name = "echo"
        spec_from_bus = False
    sys.exit(Echo(ServiceSettings.load()).run())
""")


def _wait_line(proc: subprocess.Popen, prefix: str, timeout_s: float = 10.0) -> str:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        line = proc.stdout.readline()  # type: ignore[union-attr]
        if line.startswith(prefix):
            return line
    raise AssertionError(f"no line starting {prefix!r}")


def test_router_and_service_processes_stop_on_sigterm() -> None:
    ep = free_tcp_endpoint()
    router = subprocess.Popen(
        [sys.executable, "-m", "bus.router", "--listen", ep],
        env=ENV,
        stdout=subprocess.PIPE,
        text=True,
    )
    service = None
    try:
        assert ep in _wait_line(router, "ready")
        env = {**ENV, "RMAE_ROBOT": "toy", "RMAE_ZENOH_CONNECT": ep}
        service = subprocess.Popen([sys.executable, "-c", SERVICE], env=env)
        with zenoh.open(build_config(connect=[ep])) as s:
            status = None
            end = time.monotonic() + 15
            while status is None and time.monotonic() < end:
                try:
                    status = request(s, keys.status("toy", "echo"), None, m.Status, 0.5)
                except Exception:
                    time.sleep(0.1)
            assert status is not None and status.service == "echo"
            service.send_signal(signal.SIGTERM)
            assert service.wait(10) == 0
            end = time.monotonic() + 3.0
            while _tokens(s) and time.monotonic() < end:
                time.sleep(0.05)
            assert _tokens(s) == []
        router.send_signal(signal.SIGINT)
        assert router.wait(10) == 0
    finally:
        for p in (service, router):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(5)


def _tokens(session: zenoh.Session) -> list[str]:
    replies = session.liveliness().get(keys.alive_all("toy"), timeout=0.5)
    return [str(r.ok.key_expr) for r in replies if r.ok is not None]


def test_a_service_waits_for_its_router_and_still_stops_on_sigterm() -> None:
    ep = free_tcp_endpoint()
    env = {**ENV, "RMAE_ROBOT": "toy", "RMAE_ZENOH_CONNECT": ep}
    early = subprocess.Popen([sys.executable, "-c", SERVICE], env=env)
    waiting = subprocess.Popen(
        [sys.executable, "-c", SERVICE], env=env, stderr=subprocess.PIPE, text=True
    )
    try:
        # it says so after 2 s of waiting, long after its SIGTERM handler is in place
        end = time.monotonic() + 20
        line = ""
        while "waiting for a router" not in line and time.monotonic() < end:
            line = waiting.stderr.readline()  # type: ignore[union-attr]
        assert "waiting for a router" in line
        waiting.send_signal(signal.SIGTERM)
        assert waiting.wait(10) == 0
        router = subprocess.Popen(
            [sys.executable, "-m", "bus.router", "--listen", ep],
            env=ENV,
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            _wait_line(router, "ready")
            with zenoh.open(build_config(connect=[ep])) as s:
                status = None
                end = time.monotonic() + 15
                while status is None and time.monotonic() < end:
                    try:
                        status = request(s, keys.status("toy", "echo"), None, m.Status, 0.5)
                    except Exception:
                        time.sleep(0.1)
                assert status is not None  # the early service connected once the router came
            early.send_signal(signal.SIGTERM)
            assert early.wait(10) == 0
        finally:
            router.send_signal(signal.SIGTERM)
            router.wait(10)
    finally:
        for p in (early, waiting):
            if p.poll() is None:
                p.kill()
                p.wait(5)


SPEC_WAITER = textwrap.dedent("""
    import sys
    from bus import ServiceBase, ServiceSettings
    class Waiter(ServiceBase):
        name = "waiter"
        def setup(self):
            self.wait_for_spec(60.0)  # no gateway: this would wait a minute
    sys.exit(Waiter(ServiceSettings.load()).run())
""")


def test_sigterm_ends_a_wait_for_the_spec(endpoint) -> None:
    env = {**ENV, "RMAE_ROBOT": "toy", "RMAE_ZENOH_CONNECT": endpoint}
    proc = subprocess.Popen([sys.executable, "-c", SPEC_WAITER], env=env)
    try:
        with zenoh.open(build_config(connect=[endpoint])) as s:
            end = time.monotonic() + 15
            while "rmae/toy/alive/waiter" not in _tokens(s) and time.monotonic() < end:
                time.sleep(0.05)
            assert "rmae/toy/alive/waiter" in _tokens(s)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
        assert time.monotonic() - t0 < 3.0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
