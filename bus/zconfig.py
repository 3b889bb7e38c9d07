"""The one place that builds zenoh configurations: file → settings/env → explicit overrides.

Without a file, the project defaults apply: client mode towards the router, multicast scouting
off, retry forever to connect (a client may start before its router), shared memory off (it does
not cross containers). A router gets ``scouting.delay: 0`` so it opens without a 500 ms pause.

A process with credentials (``RMAE_ZENOH_CREDENTIALS``, bus/credentials.py) authenticates with
them (transport auth usrpwd); with ``RMAE_ZENOH_TLS_ROOT_CA`` it checks a ``tls/`` router's
certificate against that CA. A secured router comes from ``router_config(..., users_file=...)``:
it checks passwords and applies the policy of bus/access.py.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import zenoh

from bus.credentials import Credentials, TlsFiles, read_credentials
from bus.settings import ServiceSettings

CLIENT_DEFAULTS: dict[str, Any] = {
    "scouting/multicast/enabled": False,
    "scouting/gossip/enabled": False,
    "connect/timeout_ms": -1,
    "connect/exit_on_failure": False,
    "connect/retry": {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2},
    "transport/shared_memory/enabled": False,
    "transport/link/tx/lease": 2000,
}
ROUTER_DEFAULTS: dict[str, Any] = {
    "mode": "router",
    "scouting/multicast/enabled": False,
    "scouting/delay": 0,
    "transport/shared_memory/enabled": False,
    "transport/link/tx/lease": 2000,
}


CREDENTIALS_ENV = "RMAE_ZENOH_CREDENTIALS"


class ZenohConfigError(ValueError):
    """A zenoh config file or value that zenoh refused."""


def _insert(conf: zenoh.Config, path: str, value: Any) -> None:
    try:
        conf.insert_json5(path, json.dumps(value))
    except Exception as exc:  # zenoh raises ZError for unknown paths or bad values
        raise ZenohConfigError(f"zenoh config {path} = {value!r}: {exc}") from exc


def build_config(
    *,
    mode: str = "client",
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    credentials: Credentials | str | Path | bool | None = None,
    tls_root_ca: str | Path | None = None,
) -> zenoh.Config:
    """A zenoh config: the file if given (else project defaults for ``mode``), then endpoints,
    then the identity (``credentials``: a Credentials or its file; None: the file
    ``$RMAE_ZENOH_CREDENTIALS`` names, if set; False: none) and the CA a TLS router's
    certificate must chain to, then ``overrides`` (json5 paths such as
    ``"transport/link/tx/lease"``). A client with credentials cannot join an open router."""
    if credentials is None and mode == "client":
        credentials = os.environ.get(CREDENTIALS_ENV) or None
    if credentials is True:
        raise ZenohConfigError("credentials=True: give a Credentials or a file")
    if config_file is not None:
        try:
            conf = zenoh.Config.from_file(str(config_file))
        except Exception as exc:
            raise ZenohConfigError(f"zenoh config file {config_file}: {exc}") from exc
    else:
        conf = zenoh.Config()
        defaults = ROUTER_DEFAULTS if mode == "router" else {"mode": mode, **CLIENT_DEFAULTS}
        for path, value in defaults.items():
            _insert(conf, path, value)
    if connect:
        _insert(conf, "connect/endpoints", list(connect))
    if listen:
        _insert(conf, "listen/endpoints", list(listen))
    if credentials is not None and credentials is not False:
        if not isinstance(credentials, Credentials):
            credentials = read_credentials(credentials)
        _insert(conf, "transport/auth/usrpwd/user", credentials.user)
        _insert(conf, "transport/auth/usrpwd/password", credentials.password)
    if tls_root_ca is not None:
        _insert(conf, "transport/link/tls/root_ca_certificate", str(tls_root_ca))
    for path, value in (overrides or {}).items():
        _insert(conf, path, value)
    return conf


def config_from_settings(
    settings: ServiceSettings, overrides: Mapping[str, Any] | None = None
) -> zenoh.Config:
    """The config of a service process (``RMAE_ZENOH_*`` settings)."""
    extra = dict(overrides or {})
    if settings.zenoh_config is not None:
        extra.setdefault("mode", settings.zenoh_mode)
    return build_config(
        mode=settings.zenoh_mode,
        connect=settings.zenoh_connect,
        listen=settings.zenoh_listen,
        config_file=settings.zenoh_config,
        overrides=extra,
        credentials=settings.zenoh_credentials or False,  # settings have read the environment
        tls_root_ca=settings.zenoh_tls_root_ca,
    )


def router_config(
    listen: Sequence[str],
    config_file: str | Path | None = None,
    *,
    users_file: str | Path | None = None,
    tls: TlsFiles | None = None,
) -> zenoh.Config:
    """The config of a Python router listening on ``listen``: open to every client, or, with
    ``users_file`` (``user:password`` lines), only to those users and as bus/access.py allows.
    ``tls`` gives the certificate and key of its ``tls/`` endpoints."""
    overrides: dict[str, Any] = {}
    if users_file is not None:
        path = Path(users_file)
        if not path.is_file():
            raise ZenohConfigError(f"router users file {path}: does not exist")
        from bus.access import router_security  # the policy is a router's concern only

        overrides.update(router_security(path, tls))
    elif tls is not None:
        overrides["transport/link/tls/listen_certificate"] = str(tls.certificate)
        overrides["transport/link/tls/listen_private_key"] = str(tls.private_key)
    return build_config(mode="router", listen=listen, config_file=config_file, overrides=overrides)
