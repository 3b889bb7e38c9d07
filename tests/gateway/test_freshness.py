"""Stale, replayed and foreign-frame commands never actuate; a holder that leaves hands back."""

from __future__ import annotations

import numpy as np
import pytest

from hw_gateway.safety import Arbiter, Refusal


@pytest.fixture
def arb(elbow1):
    # period 0.01 s: a command may answer a frame at most 10 frames old
    return Arbiter.for_control(elbow1.control, watchdog_timeout_s=0.1)


def _l(elbow1):
    return np.zeros(elbow1.M)


def test_a_command_for_an_old_frame_is_refused_as_stale(arb, elbow1):
    l = _l(elbow1)
    assert arb.submit("controller", l, l, 0.0, frames=(90, 100)).applied
    d = arb.submit("controller", l, l, 0.01, frames=(89, 95))
    assert d.refused is Refusal.REPLAYED
    d = arb.submit("controller", l, l, 0.02, frames=(91, 96))
    assert d.applied
    d = arb.submit("controller", l, l, 0.5, frames=(92, 150))
    assert d.refused is Refusal.STALE and d.l_ref_mm is None
    assert arb.refusals == {"replayed": 1, "stale": 1}
    assert arb.applied == 2


def test_a_command_for_a_frame_not_published_is_refused(arb, elbow1):
    # a restarted gateway counts from 0 again: commands for its predecessor's frames are foreign
    l = _l(elbow1)
    d = arb.submit("controller", l, l, 0.0, frames=(5000, 12))
    assert d.refused is Refusal.UNKNOWN_FRAME
    assert arb.submit("controller", l, l, 0.0, frames=(12, 12)).applied


def test_replays_are_judged_per_source(arb, elbow1):
    l = _l(elbow1)
    assert arb.submit("controller", l, l, 0.0, frames=(10, 10)).applied
    assert arb.authority.take("verifier")
    # the verifier's first command answers the same frame the controller's last one did
    assert arb.submit("verifier", l, l, 0.0, frames=(10, 10)).applied
    assert arb.submit("verifier", l, l, 0.0, frames=(10, 11)).refused is Refusal.REPLAYED


def test_a_holder_that_leaves_hands_authority_back(arb, elbow1):
    assert arb.authority.take("verifier")
    assert not arb.release_lost("controller", 1.0)  # the default holder is never "lost"
    assert not arb.release_lost("estimator", 1.0)
    assert arb.release_lost("verifier", 1.0)
    assert arb.authority.holder == "controller" and arb.holders_lost == 1
    assert not arb.watchdog.poll(1.05)  # the controller gets a watchdog period to answer
