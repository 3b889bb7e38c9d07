"""Tiny dummy services and a compose file declaring them, for the launcher tests."""

from __future__ import annotations

import textwrap
from pathlib import Path

# A bus service that reports what the launcher gave it on its status.
ECHO = textwrap.dedent("""
    import os, sys
    from bus import ServiceBase
    class Echo(ServiceBase):
        name = os.environ["ECHO_NAME"]
        spec_from_bus = False
        def status_detail(self):
            keys = ("RMAE_LOCKSTEP", "RMAE_ZENOH_CONNECT", "RMAE_ROBOT", "ECHO_DATA", "ECHO_EXTRA")
            return {k: os.environ.get(k) for k in keys}
    print("echo", Echo.name, "starting", flush=True)
    sys.exit(Echo.main())  # logging set up as every service's: "<name> up on robot <robot>"
""")

CRASH = textwrap.dedent("""
    import sys, time
    print("crash: about to fail", flush=True)
    time.sleep(0.5)
    print("crash: giving up", flush=True)
    sys.exit(3)
""")

STUBBORN = textwrap.dedent("""
    import signal, time
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    print("stubborn: ignoring SIGTERM", flush=True)
    while True:
        time.sleep(0.1)
""")

COMPOSE = """
name: test
x-env: &env
  RMAE_ROBOT: ${{TEST_ROBOT:-toy}}
  RMAE_ZENOH_CONNECT: tcp/zenohd:7447
  RMAE_LOCKSTEP: "false"
services:
  zenohd:
    image: eclipse/zenoh:1.10.2
  alpha:
    image: test
    command: ["python", "-m", "dummy_echo"]
    environment:
      <<: *env
      ECHO_NAME: alpha
      ECHO_DATA: /data/store
    volumes: ["alpha-data:/data"]
    depends_on: {{zenohd: {{condition: service_healthy}}, beta: {{condition: service_started}}}}
  beta:
    image: test
    command: python -m dummy_echo
    cpu_shares: 128
    environment:
      - RMAE_ROBOT=toy
      - ECHO_NAME=beta
  hw-only:
    image: test
    profiles: ["hw"]
    command: ["python", "-m", "dummy_echo"]
    environment: {{ECHO_NAME: hwonly}}
{extra}
volumes:
  alpha-data: {{}}
"""


def write_compose(project: Path, extra: str = "") -> Path:
    path = project / "compose.yaml"
    path.write_text(COMPOSE.format(extra=textwrap.indent(extra.strip("\n"), "  ")))
    return path
