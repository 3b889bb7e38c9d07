"""Container healthcheck: exit 0 when a service answers its status query, else 1.

    python -m bus.health model_store [--timeout 2]

It connects like the service itself (``RMAE_ROBOT``, ``RMAE_ZENOH_CONNECT``, ...) and asks
``rmae/<robot>/svc/<service>/status``; the status must name that service.
"""

from __future__ import annotations

import argparse
import sys
import threading
from collections.abc import Sequence

import zenoh

from bus.service import RequestError, request
from bus.settings import ServiceSettings
from bus.zconfig import config_from_settings
from schemas import keys
from schemas.messages import Status


def check(service: str, settings: ServiceSettings, timeout_s: float) -> str | None:
    """None when healthy, else why not."""
    box: dict[str, str | None] = {}

    def probe() -> None:
        try:
            with zenoh.open(config_from_settings(settings)) as session:
                key = keys.status(settings.robot, service)
                status = request(session, key, None, Status, timeout_s)
                box["why"] = None if status.service == service else f"{key} is {status.service}"
        except (RequestError, zenoh.ZError, ValueError) as exc:
            box["why"] = str(exc)

    # zenoh.open waits for the router forever: bound the whole probe
    thread = threading.Thread(target=probe, daemon=True)
    thread.start()
    thread.join(timeout_s + 1.0)
    return box.get("why", f"no router at {settings.zenoh_connect} within {timeout_s + 1.0:g} s")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bus.health")
    parser.add_argument("service", help="the service's bus name (ServiceBase.name)")
    parser.add_argument("--timeout", type=float, default=2.0, help="seconds")
    args = parser.parse_args(argv)
    why = check(args.service, ServiceSettings.load(), args.timeout)
    if why is not None:
        print(f"unhealthy: {why}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
