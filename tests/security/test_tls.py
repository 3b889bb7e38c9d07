"""TLS on loopback: a secured router on tls/, certificates made here with the openssl CLI."""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh

from bus import request
from bus.credentials import USERS_FILE, TlsFiles, credentials_file, ensure_credentials
from bus.router import free_tcp_endpoint, router
from bus.zconfig import build_config
from launcher import Launcher
from schemas import keys
from schemas.messages import Status
from tests.launcher.launcher_dummies import ECHO, write_compose

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="no openssl CLI")


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=30)


@pytest.fixture(scope="module")
def tls(tmp_path_factory: pytest.TempPathFactory) -> TlsFiles:
    """A CA and a server certificate for localhost signed by it."""
    d = tmp_path_factory.mktemp("tls")
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out",
             "ca.pem", "-days", "2", "-subj", "/CN=rmae test CA", cwd=d)  # fmt: skip
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "server.key", "-out",
             "server.csr", "-subj", "/CN=localhost", cwd=d)  # fmt: skip
    (d / "ext.cnf").write_text("subjectAltName=DNS:localhost\n")
    _openssl("x509", "-req", "-in", "server.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
             "-CAcreateserial", "-out", "server.pem", "-days", "2", "-extfile", "ext.cnf",
             cwd=d)  # fmt: skip
    return TlsFiles(d / "server.pem", d / "server.key", d / "ca.pem")


def _open(ep: str, creds: Path, root_ca: Path | None) -> zenoh.Session:
    conf = build_config(
        connect=[ep], credentials=creds, tls_root_ca=root_ca,
        overrides={"connect/timeout_ms": 1500},
    )  # fmt: skip
    return zenoh.open(conf)


def test_a_tls_router_talks_to_clients_that_trust_its_ca(tls: TlsFiles, tmp_path: Path) -> None:
    creds = ensure_credentials(tmp_path / "creds")
    ep = free_tcp_endpoint().replace("tcp/127.0.0.1:", "tls/localhost:")
    with router([ep], users_file=creds / USERS_FILE, tls=tls):
        got = threading.Event()
        gw = _open(ep, credentials_file(creds, "gateway"), tls.root_ca)
        ro = _open(ep, credentials_file(creds, "inspect"), tls.root_ca)
        with gw, ro, ro.declare_subscriber("rmae/toy/sensors", lambda _s: got.set()):
            end = time.monotonic() + 5
            while not got.is_set() and time.monotonic() < end:
                gw.put("rmae/toy/sensors", b"frame")
                got.wait(0.1)
            assert got.is_set()
        # a client that does not trust the CA, or speaks plain tcp to it, gets nowhere
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            _open(ep, credentials_file(creds, "gateway"), None)
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            _open(ep.replace("tls/", "tcp/"), credentials_file(creds, "gateway"), None)


def test_the_launcher_runs_its_services_over_tls(tls: TlsFiles, tmp_path: Path) -> None:
    (tmp_path / "dummy_echo.py").write_text(ECHO)
    repo = Path(__file__).resolve().parents[2]
    env = {"PYTHONPATH": os.pathsep.join([str(tmp_path), str(repo)])}
    up = Launcher(write_compose(tmp_path), services=["beta"], env=env, tls=tls,
                  state_dir=tmp_path / "state", log=io.StringIO())  # fmt: skip
    assert up.endpoint.startswith("tls/localhost:")
    with up, up.session() as s:
        end = time.monotonic() + 20
        while True:
            try:
                st = request(s, keys.status("toy", "beta"), None, Status, 0.5)
                break
            except Exception:
                assert time.monotonic() < end, "beta never answered over TLS"
                time.sleep(0.1)
        assert st.detail["RMAE_ZENOH_CONNECT"] == up.endpoint
