"""A zenoh router in a Python process: what the launcher and tests use in place of zenohd.

    python -m bus.router --listen tcp/127.0.0.1:7447

    python -m bus.router --listen tcp/127.0.0.1:7447 --users CREDS/users.txt   # secured
    python -m bus.router --listen tls/localhost:7447 --users ... --tls-cert C --tls-key K

It routes like zenohd (the wheel has no REST plugin and no storages). Multicast scouting is off
and ``scouting.delay`` is 0. With ``--users`` it admits only those users (transport auth usrpwd)
and applies bus/access.py's policy; without, the bus is open to anyone who reaches it. It prints
``ready <endpoints>`` once listening and exits cleanly on SIGTERM/SIGINT.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import socket
import sys
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path

import zenoh

from bus.credentials import TlsFiles
from bus.service import install_stop_signals
from bus.zconfig import router_config

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/<host>:<port>`` endpoint on a port that was free a moment ago."""
    with socket.socket() as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


@contextlib.contextmanager
def router(
    listen: Sequence[str],
    config_file: str | None = None,
    *,
    users_file: str | Path | None = None,
    tls: TlsFiles | None = None,
) -> Iterator[zenoh.Session]:
    """An in-process router session listening on ``listen`` (for tests); secured with
    ``users_file``."""
    conf = router_config(list(listen), config_file, users_file=users_file, tls=tls)
    with zenoh.open(conf) as session:
        yield session


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bus.router", description=__doc__)
    parser.add_argument("--listen", action="append", help=f"endpoint (default {DEFAULT_LISTEN})")
    parser.add_argument("--config", help="a zenoh JSON5 config file (mode is forced to router)")
    parser.add_argument("--users", help="user:password lines: admit only these, apply the policy")
    parser.add_argument("--tls-cert", help="PEM certificate of the tls/ endpoints")
    parser.add_argument("--tls-key", help="PEM private key of the tls/ endpoints")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s router %(message)s")
    listen = args.listen or [DEFAULT_LISTEN]
    if bool(args.tls_cert) != bool(args.tls_key):
        parser.error("--tls-cert and --tls-key go together")
    tls = TlsFiles(Path(args.tls_cert), Path(args.tls_key)) if args.tls_cert else None
    stop = threading.Event()
    install_stop_signals(stop)
    mode = "secured (users, access control)" if args.users else "OPEN (no authentication)"
    try:
        with router(listen, args.config, users_file=args.users, tls=tls) as session:
            print(f"ready {' '.join(listen)} zid={session.zid()} {mode}", flush=True)
            while not stop.wait(0.5):
                pass
    except Exception as exc:
        print(f"router failed on {listen}: {exc}", file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
