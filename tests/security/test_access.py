"""The policy on a real secured router (loopback): who may put, answer, hold tokens, connect."""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from bus import ServiceBase, ServiceSettings
from bus.access import POLICY, READ_ONLY
from bus.credentials import (
    USERS_FILE,
    CredentialsError,
    credentials_file,
    ensure_credentials,
    read_credentials,
)
from bus.router import free_tcp_endpoint, router
from bus.zconfig import build_config
from schemas import keys

ROBOT = "toy"
TOPICS = sorted({*keys.TOPICS, "detector"})


def _open(ep: str, creds: Path | None, **conf) -> zenoh.Session:
    overrides = {"connect/timeout_ms": 1500, **conf}
    return zenoh.open(build_config(connect=[ep], credentials=creds, overrides=overrides))


@pytest.fixture(scope="module")
def creds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return ensure_credentials(tmp_path_factory.mktemp("creds"))


@pytest.fixture(scope="module")
def bus(creds: Path) -> Iterator[tuple[str, dict[str, zenoh.Session]]]:
    """A secured router and one session per identity."""
    ep = free_tcp_endpoint()
    with router([ep], users_file=creds / USERS_FILE):
        sessions = {name: _open(ep, credentials_file(creds, name)) for name in POLICY}
        try:
            yield ep, sessions
        finally:
            for s in sessions.values():
                s.close()


def test_credentials_are_private_and_kept(creds: Path) -> None:
    assert os.stat(creds).st_mode & 0o777 == 0o700
    for name in POLICY:
        path = credentials_file(creds, name)
        assert path.stat().st_mode & 0o777 == 0o600
        assert read_credentials(path).user == name
    users = (creds / USERS_FILE).read_text()
    assert (creds / USERS_FILE).stat().st_mode & 0o777 == 0o600
    before = read_credentials(credentials_file(creds, "gateway"))
    ensure_credentials(creds)  # a second start keeps the passwords
    assert read_credentials(credentials_file(creds, "gateway")) == before
    assert (creds / USERS_FILE).read_text() == users
    assert "password" not in repr(before) and before.password not in repr(before)


def test_bad_credentials_files_are_named(tmp_path: Path) -> None:
    missing = tmp_path / "nope.json"
    with pytest.raises(CredentialsError, match=f"{missing}: does not exist"):
        read_credentials(missing)
    open_file = tmp_path / "open.json"
    open_file.write_text(json.dumps({"user": "a", "password": "b"}))
    open_file.chmod(0o644)
    with pytest.raises(CredentialsError, match="group or others may read it .* chmod 600"):
        read_credentials(open_file)
    bad = tmp_path / "bad.json"
    bad.write_text("user=a")
    bad.chmod(0o600)
    with pytest.raises(CredentialsError, match=f"{bad}: not JSON"):
        read_credentials(bad)
    with pytest.raises(CredentialsError, match="nope.json: does not exist"):
        build_config(connect=["tcp/127.0.0.1:1"], credentials=missing)


def test_only_the_granted_identities_puts_arrive(bus, creds: Path) -> None:
    ep, sessions = bus
    got: set[tuple[str, str]] = set()
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        with lock:
            got.add((str(sample.key_expr).rsplit("/", 1)[-1], sample.payload.to_bytes().decode()))

    # the read-only identity may subscribe to everything (the scenario may not: a subscription
    # to rmae/toy/* is wider than any of its grants); a session of its own listens, as a
    # session's own puts reach its own subscribers without the router
    listener = _open(ep, credentials_file(creds, READ_ONLY))
    with listener, listener.declare_subscriber(f"rmae/{ROBOT}/*", on_sample):
        time.sleep(0.3)
        for name, s in sessions.items():
            for topic in TOPICS:
                s.put(f"rmae/{ROBOT}/{topic}", name.encode())
        expected = {(t, n) for n, g in POLICY.items() for t in g.puts}
        end = time.monotonic() + 5
        while time.monotonic() < end and not expected <= got:
            time.sleep(0.05)
        time.sleep(0.3)  # what should not come has had its chance
    assert got == expected
    assert ("command", READ_ONLY) not in got and ("rupture", "controller") not in got
    assert {n for t, n in got if t == "command"} == {"controller", "verifier"}


def test_statuses_and_latched_values_are_everyones_to_read(bus) -> None:
    _, sessions = bus
    status = f"rmae/{ROBOT}/svc/gateway/status"

    def on_query(query: zenoh.Query) -> None:
        with query:
            query.reply(status, b"gateway")

    q = sessions["gateway"].declare_queryable(status, on_query)
    try:
        time.sleep(0.3)
        for name in (READ_ONLY, "controller", "scenario", "operator"):
            assert _replies(sessions[name], f"rmae/{ROBOT}/svc/*/status") == ["gateway"], name
    finally:
        q.undeclare()


def _replies(session: zenoh.Session, key: str) -> list[str]:
    out = []
    for r in session.get(key, timeout=1.0):
        if r.ok is not None:
            out.append(r.ok.payload.to_bytes().decode())
    return sorted(out)


def test_only_a_service_answers_on_its_own_keys(bus) -> None:
    _, sessions = bus
    authority = f"rmae/{ROBOT}/svc/gateway/authority"

    def answer(name: str):
        def on_query(query: zenoh.Query) -> None:
            with query:
                query.reply(authority, name.encode())

        return on_query

    qs = [sessions[n].declare_queryable(authority, answer(n)) for n in ("gateway", "controller")]
    try:
        time.sleep(0.3)
        assert _replies(sessions["verifier"], authority) == ["gateway"]  # no impostor
        assert _replies(sessions[READ_ONLY], authority) == []  # asking for authority: denied
        # a wildcard get only reads, but the router cannot tell it from a wider grant: refused
        assert _replies(sessions[READ_ONLY], f"rmae/{ROBOT}/**") == []
    finally:
        for q in qs:
            q.undeclare()


def test_liveliness_tokens_only_under_the_own_name(bus) -> None:
    _, sessions = bus
    tokens = [
        sessions["gateway"].liveliness().declare_token(f"rmae/{ROBOT}/alive/gateway"),
        sessions["controller"].liveliness().declare_token(f"rmae/{ROBOT}/alive/verifier"),
        sessions[READ_ONLY].liveliness().declare_token(f"rmae/{ROBOT}/alive/inspect"),
    ]
    try:
        time.sleep(0.3)
        replies = sessions["scenario"].liveliness().get(f"rmae/{ROBOT}/alive/*", timeout=1.0)
        alive = sorted(str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok)
        assert alive == ["gateway"]
    finally:
        for t in tokens:
            t.undeclare()


def test_no_credentials_or_a_wrong_password_cannot_connect(bus, creds: Path, tmp_path) -> None:
    ep, _ = bus
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"user": "controller", "password": "guessed"}))
    wrong.chmod(0o600)
    for what in (None, wrong):
        t0 = time.monotonic()
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            _open(ep, what)
        assert time.monotonic() - t0 < 5
    _open(ep, credentials_file(creds, READ_ONLY)).close()  # the right one does


def test_a_service_with_a_missing_credentials_file_says_which(tmp_path: Path) -> None:
    missing = tmp_path / "gateway.json"
    settings = ServiceSettings(robot=ROBOT, zenoh_connect=["tcp/127.0.0.1:1"],
                               zenoh_credentials=missing)  # fmt: skip
    with pytest.raises(CredentialsError, match=f"credentials file {missing}: does not exist"):
        ServiceBase(settings).open()
