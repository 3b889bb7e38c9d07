"""Arbitration, safety limits and the watchdog, as pure logic."""

from __future__ import annotations

import numpy as np
import pytest

from hw_gateway.safety import Arbiter, Authority, Clip, Refusal


@pytest.fixture
def arb(elbow1):
    return Arbiter.for_control(elbow1.control, watchdog_timeout_s=0.1)


def _mid(elbow1):
    lo, hi = elbow1.control.length_range_mm
    return np.full(elbow1.M, 0.5 * (lo + hi))


def test_only_the_authority_commands(arb, elbow1):
    l = _mid(elbow1)
    assert arb.submit("controller", l, l, 0.0).applied
    d = arb.submit("verifier", l, l, 0.01)
    assert d.refused is Refusal.NOT_AUTHORITY and d.l_ref_mm is None
    assert arb.authority.take("verifier")
    assert arb.submit("verifier", l, l, 0.02).applied
    assert arb.submit("controller", l, l, 0.03).refused is Refusal.NOT_AUTHORITY
    assert not arb.authority.release("controller")
    assert arb.authority.release("verifier")
    assert arb.submit("controller", l, l, 0.04).applied
    assert arb.refusals == {"not_authority": 2}


def test_authority_cannot_be_stolen_from_a_verifier():
    a = Authority()
    assert a.take("verifier")
    assert not a.take("manual")
    assert a.holder == "verifier"


@pytest.mark.parametrize(
    ("cmd", "reason"),
    [
        (np.zeros(2), Refusal.WRONG_SHAPE),
        ("abc", Refusal.WRONG_SHAPE),
        ([[1.0, 2.0, 3.0]], Refusal.WRONG_SHAPE),
        (np.array([1.0, np.nan, 1.0]), Refusal.NOT_FINITE),
        (np.array([1.0, np.inf, 1.0]), Refusal.NOT_FINITE),
    ],
)
def test_malformed_commands_are_refused(arb, elbow1, cmd, reason):
    d = arb.submit("controller", cmd, _mid(elbow1), 0.0)
    assert d.refused is reason and not d.applied
    assert arb.refusals[reason.value] == 1 and arb.applied == 0


def test_inactive_refuses(arb, elbow1):
    l = _mid(elbow1)
    assert arb.submit("controller", l, l, 0.0, active=False).refused is Refusal.INACTIVE


def test_range_rate_and_tension_limits(arb, elbow1):
    c = elbow1.control
    lo, hi = c.length_range_mm
    l_cur = _mid(elbow1)
    d = arb.submit("controller", np.full(elbow1.M, hi + 1000.0), l_cur, 0.0)
    assert Clip.RANGE in d.clipped and Clip.RATE in d.clipped
    step = c.length_rate_max_mm_per_s * c.period_s
    np.testing.assert_allclose(d.l_ref_mm, np.minimum(l_cur + step, hi))
    # a very short l_ref would ask for more than the largest tension
    arb2 = Arbiter.for_control(c, 0.1)
    arb2.limits.rate_max_mm_per_s = 1e9
    d = arb2.submit("controller", l_cur - 10_000.0, l_cur, 0.0)
    assert Clip.TENSION in d.clipped
    f_send = c.f_bias_n + c.k_stiff_n_per_mm * (l_cur - d.l_ref_mm)
    assert np.all(f_send <= c.tension_max_n + 1e-9)
    assert np.all(d.l_ref_mm >= lo)


def test_rate_limit_is_one_period_whatever_the_gap(arb, elbow1):
    # the plant makes a command's whole change within its next period: a gap since the last
    # command must not allow a bigger step, nor a second command in the same period a second one
    c = elbow1.control
    step = c.length_rate_max_mm_per_s * c.period_s
    l = _mid(elbow1)
    arb.submit("controller", l, l, 0.0)
    d = arb.submit("controller", l + 1000.0, l, 0.05)
    np.testing.assert_allclose(d.l_ref_mm, l + step)
    d = arb.submit("controller", l + 1000.0, l, 0.05)
    np.testing.assert_allclose(d.l_ref_mm, l + step)
    d = arb.submit("controller", l + 1000.0, l, 0.06)
    np.testing.assert_allclose(d.l_ref_mm, l + 2 * step)


def test_watchdog_holds_when_commands_stop_and_says_so(arb, elbow1, caplog):
    l = _mid(elbow1)
    d = arb.submit("controller", l - 1.0, l, 0.0)
    assert arb.hold_command(l, 0.05) is None
    with caplog.at_level("WARNING"):
        held = arb.hold_command(l, 0.2)
    assert held is not None and np.array_equal(held, d.l_ref_mm)
    assert arb.status()["watchdog_holding"] and arb.watchdog.trips == 1
    assert "holding posture" in caplog.text
    assert arb.hold_command(l, 0.3) is not None and arb.watchdog.trips == 1
    arb.submit("controller", l, l, 0.31)
    assert not arb.watchdog.holding
    assert arb.hold_command(l, 0.32) is None


def test_watchdog_holds_current_lengths_if_never_commanded(arb, elbow1):
    l = _mid(elbow1)
    assert arb.hold_command(l, 0.0) is None
    held = arb.hold_command(l, 0.5)
    np.testing.assert_array_equal(held, l)
