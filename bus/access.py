"""Who may do what on the bus: the one policy, from which both routers' access control comes.

Every process has its own zenoh identity (transport auth ``usrpwd``: a user name and a password,
the user name being the identity). ``POLICY`` says, per identity, which topics it puts, which
keys it answers gets on, which topics it reads and which requests (``<service>/<op>``) it makes;
everything else is denied by the router. Keys are relative to ``rmae/<robot>/`` and hold for every
robot (``rmae/*/...``).

    access_control(POLICY)          # the router's access_control block (zenoh 1.x format)
    router_security(users_file)     # that, plus usrpwd checking, as zenoh config overrides
    zenohd_config()                 # deploy/zenohd.json5, written by ``python -m bus.access``

What every identity gets besides its own grants: reading the robot spec, the status of every
service (``svc/*/status``) and liveliness. A bus service (``service=True``) also holds
``alive/<identity>`` and answers on ``svc/<identity>/**``. The router forwards (egress) anything
under ``rmae/**``: what a client may declare or send (ingress) is what decides.

A zenoh ACL rule applies to a message only when the rule's key expression includes the message's
key (a subscription to ``rmae/**`` is not covered by a rule on ``rmae/*/sensors``), so the
inspection identity is granted ``rmae/**`` for its subscriptions, and only named keys for gets:
a get on a request key (``svc/gateway/authority``) acts, a wildcard get only reads.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bus.credentials import READ_ONLY_IDENTITY, TlsFiles
from schemas import keys

ANY_ROBOT = f"{keys.ROOT}/*"
EVERYTHING = f"{keys.ROOT}/**"
ALL_MESSAGES = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)
READ_ONLY = READ_ONLY_IDENTITY  # the identity of rmae record and the zenoh CLI
ALL_TOPICS = tuple(sorted({*keys.TOPICS, "detector"}))


@dataclass(frozen=True)
class Grant:
    """What one identity may do, beyond what every identity may (spec, statuses, liveliness)."""

    puts: tuple[str, ...] = ()  # topics it publishes
    answers: tuple[str, ...] = ()  # topics it answers gets on (its latched values)
    reads: tuple[str, ...] = ()  # topics it subscribes to and gets
    calls: tuple[str, ...] = ()  # requests it makes, "<service>/<op>"
    service: bool = True  # a bus service: alive/<identity> and svc/<identity>/**
    reads_everything: bool = False  # subscribes to rmae/** (recording, inspection)


# The bindings of each process (docs/architecture.md's table), stated as permissions.
POLICY: dict[str, Grant] = {
    "gateway": Grant(puts=("sensors", "spec"), answers=("spec",), reads=("command", "rupture")),
    "controller": Grant(puts=("command",), reads=("sensors", "target", "model", "rupture")),
    "estimator": Grant(puts=("estimate",), reads=("sensors", "model", "rupture")),
    "detector": Grant(
        puts=("anomaly", "detector"),
        answers=("detector",),
        reads=("sensors", "model", "rupture"),
        calls=("model_store/detector_state",),
    ),
    "learner": Grant(
        puts=("model", "samples"),
        answers=("model", "samples"),
        reads=("sensors", "anomaly", "target", "rupture"),
        calls=("model_store/latest", "model_store/learner_samples"),
    ),
    "model_store": Grant(
        puts=("model",),
        reads=("model", "rupture", "detector", "samples"),
        calls=("learner/load_model", "verifier/repaired"),
    ),
    "verifier": Grant(
        puts=("command", "rupture"),
        answers=("rupture",),
        reads=("anomaly", "model", "sensors", "command"),
        calls=("gateway/authority", "gateway/set_offset", "model_store/rupture"),
    ),
    # the system harness (the demo, the experiments): targets, the simulator's own controls,
    # and the repairs between the detection matrix's cells
    "scenario": Grant(
        puts=("target",),
        reads=ALL_TOPICS,
        calls=(
            "gateway/sim_rupture",
            "gateway/sim_repair",
            "gateway/sim_effect",
            "model_store/list",
            "model_store/restore",
            "verifier/maintenance",
        ),
    ),
    # rmae repair: maintenance holds, the repair of a twin, restoring a snapshot
    "operator": Grant(
        reads=ALL_TOPICS,
        calls=(
            "verifier/maintenance",
            "verifier/verify",
            "gateway/sim_repair",
            "model_store/restore",
            "model_store/list",
        ),
        service=False,
    ),
    READ_ONLY: Grant(
        reads=ALL_TOPICS, calls=("model_store/list",), service=False, reads_everything=True
    ),
}


class PolicyError(ValueError):
    """A grant that names a request badly."""


def _topic(name: str) -> str:
    # a name, not a member of keys.TOPICS: a grant may precede its topic (tests/security checks
    # that every topic of keys.TOPICS has its writers here)
    return f"{ANY_ROBOT}/{keys.check_chunk(name, 'topic')}"


def _call(call: str) -> str:
    service, sep, op = call.partition("/")
    if not sep:
        raise PolicyError(f"a call is '<service>/<op>', got {call!r}")
    return f"{ANY_ROBOT}/svc/{keys.check_chunk(service, 'service')}/{keys.check_chunk(op, 'op')}"


def _rule(rule_id: str, messages: Sequence[str], key_exprs: Sequence[str], flow: str) -> Any:
    return {
        "id": rule_id,
        "messages": list(messages),
        "flows": [flow],
        "permission": "allow",
        "key_exprs": sorted(set(key_exprs)),
    }


def _own_rules(identity: str, grant: Grant) -> list[dict[str, Any]]:
    """The ingress rules of one identity (what it may declare and send)."""
    keys.check_chunk(identity, "identity")
    rules = []
    reads = [_topic(t) for t in (*grant.reads, "spec")]
    subscribes = [EVERYTHING] if grant.reads_everything else reads
    rules.append(_rule(f"{identity}/subscribe", ["declare_subscriber"], subscribes, "ingress"))
    gets = [*reads, *(_call(c) for c in grant.calls), f"{ANY_ROBOT}/svc/*/status"]
    rules.append(_rule(f"{identity}/get", ["query"], gets, "ingress"))
    if grant.puts:
        rules.append(_rule(f"{identity}/put", ["put"], [_topic(t) for t in grant.puts], "ingress"))
    answers = [_topic(t) for t in grant.answers]
    if grant.service:
        answers.append(f"{ANY_ROBOT}/svc/{identity}/**")
        token = [f"{ANY_ROBOT}/alive/{identity}"]
        rules.append(_rule(f"{identity}/alive", ["liveliness_token"], token, "ingress"))
    if answers:
        answer = ["declare_queryable", "reply"]
        rules.append(_rule(f"{identity}/answer", answer, answers, "ingress"))
    return rules


def access_control(policy: Mapping[str, Grant] | None = None) -> dict[str, Any]:
    """The router's ``access_control`` block: deny by default, each identity its grants."""
    policy = POLICY if policy is None else policy
    common = [
        _rule(
            "all/liveliness",
            ["liveliness_query", "declare_liveliness_subscriber"],
            [EVERYTHING],
            "ingress",
        ),  # fmt: skip
        _rule("all/deliver", ALL_MESSAGES, [EVERYTHING], "egress"),
    ]
    rules = list(common)
    policies = [{"id": "all", "rules": [r["id"] for r in common], "subjects": sorted(policy)}]
    for identity, grant in policy.items():
        own = _own_rules(identity, grant)
        rules.extend(own)
        policies.append({"id": identity, "rules": [r["id"] for r in own], "subjects": [identity]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [{"id": name, "usernames": [name]} for name in policy],
        "policies": policies,
    }


def router_security(
    users_file: str | Path, tls: TlsFiles | None = None, policy: Mapping[str, Grant] | None = None
) -> dict[str, Any]:
    """zenoh config overrides that make a router check passwords and apply the policy."""
    out: dict[str, Any] = {
        "transport/auth/usrpwd/dictionary_file": str(users_file),
        "access_control": access_control(policy),
    }
    if tls is not None:
        out["transport/link/tls/listen_certificate"] = str(tls.certificate)
        out["transport/link/tls/listen_private_key"] = str(tls.private_key)
    return out


# zenohd in compose: secrets are mounted under /run/secrets (compose.yaml's `secrets:`)
ZENOHD_USERS_FILE = "/run/secrets/rmae_users"


def zenohd_config() -> str:
    """deploy/zenohd.json5: compose's zenohd, with password checking and the policy."""
    conf: dict[str, Any] = {
        "mode": "router",
        # IPv4 any: container networks are IPv4 by default (binding [::] fails without IPv6)
        "listen": {"endpoints": ["tcp/0.0.0.0:7447"]},
        "scouting": {"delay": 0, "multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {
            "shared_memory": {"enabled": False},  # it does not cross containers
            "link": {"tx": {"lease": 2000}},
            "auth": {"usrpwd": {"dictionary_file": ZENOHD_USERS_FILE}},
        },
        "adminspace": {"enabled": True, "permissions": {"read": True, "write": False}},
        "plugins_loading": {"enabled": True},
        # the REST plugin's session is inside the router, where access control does not reach:
        # it listens on the container's loopback only (the healthcheck), never on the network
        "plugins": {"rest": {"http_port": "127.0.0.1:8000"}},
        "access_control": access_control(),
    }
    head = (
        "// GENERATED by `python -m bus.access zenohd > deploy/zenohd.json5` from bus/access.py:\n"
        "// do not edit. zenohd for compose.yaml (eclipse/zenoh:1.10.2): clients authenticate\n"
        "// with user/password (transport auth usrpwd, the users file is compose's secret\n"
        "// rmae_users); access control allows each identity only what bus/access.py grants.\n"
    )
    return head + json.dumps(conf, indent=2) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bus.access", description=__doc__)
    parser.add_argument("what", choices=["zenohd", "acl"], help="zenohd's config or the ACL block")
    args = parser.parse_args(argv)
    text = zenohd_config() if args.what == "zenohd" else json.dumps(access_control(), indent=2)
    sys.stdout.write(text if text.endswith("\n") else text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
