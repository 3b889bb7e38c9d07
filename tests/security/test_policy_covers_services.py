"""bus/access.py grants each process what its bindings use: a new output, feed or request in a
service's shell that the policy lacks would be silently dropped by the secured router."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from bus.access import POLICY
from schemas import keys

REPO = Path(__file__).resolve().parents[2]
SHELLS = {
    "gateway": "hw_gateway/service.py",
    "controller": "services/controller/service.py",
    "estimator": "services/estimator/service.py",
    "detector": "services/detector/service.py",
    "learner": "services/learner/service.py",
    "model_store": "services/model_store/service.py",
    "verifier": "services/verifier/service.py",
    "scenario": "experiments/harness/driver.py",
}
# the keys.<function>(robot) a binding names, as the topic it is
_KEY = r"keys\.(\w+)\(\s*(?:self\.robot|r)\s*\)"


def _topic(function: str) -> str:
    return getattr(keys, function)("r").rsplit("/", 1)[-1]


def _bindings(text: str) -> dict[str, set[str]]:
    calls = re.findall(r'self\.request\(\s*"(\w+)",\s*"(\w+)"', text)
    calls += re.findall(r'self\.call\(\s*\w+,\s*"(\w+)",\s*"(\w+)"', text)
    follows = re.search(r"follows = \(([^)]*)\)", text)
    return {
        "puts": {_topic(f) for f in re.findall(r"self\.(?:output|publisher)\(\s*" + _KEY, text)},
        "answers": {
            _topic(f) for f in re.findall(r"self\.output\(\s*" + _KEY + r"[^)]*latched=True", text)
        },
        "reads": {
            _topic(f)
            for f in re.findall(
                r"(?:self\.(?:feed|subscribe|subscribe_latched)|Feed)\(\s*" + _KEY, text
            )
        }
        | set(re.findall(r'"(\w+)"', follows.group(1) if follows else "")),
        "calls": {f"{s}/{op}" for s, op in calls if op != "status"},
    }


@pytest.mark.parametrize("identity", sorted(SHELLS))
def test_the_policy_grants_what_the_shell_binds(identity: str) -> None:
    got = _bindings((REPO / SHELLS[identity]).read_text())
    grant = POLICY[identity]
    assert got["reads"], f"no bindings found in {SHELLS[identity]}: the patterns are stale"
    granted = {"puts": set(grant.puts), "answers": set(grant.answers),
               "reads": {*grant.reads, "spec"}, "calls": set(grant.calls)}  # fmt: skip
    for what, used in got.items():
        missing = used - granted[what]
        assert not missing, f"{identity} {what} {sorted(missing)}: grant them in bus/access.py"


def test_the_patterns_find_the_bindings() -> None:
    got = _bindings((REPO / SHELLS["verifier"]).read_text())
    assert got["puts"] == {"command", "rupture"} and got["answers"] == {"rupture"}
    assert {"gateway/authority", "model_store/rupture"} <= got["calls"]
    assert {"anomaly", "model", "sensors", "command"} <= got["reads"]


def test_every_topic_has_a_writer() -> None:
    writers = {t for g in POLICY.values() for t in g.puts}
    assert set(keys.TOPICS) <= writers, sorted(set(keys.TOPICS) - writers)
