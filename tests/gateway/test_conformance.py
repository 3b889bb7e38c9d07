"""One conformance suite run against every plant backend: lifecycle, shapes, bounds, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from hw_gateway.contract import Code, Lifecycle, SimControls


def _active(make_plant, **kw):
    p = make_plant(**kw)
    assert p.configure().ok
    assert p.activate().ok
    return p


def test_lifecycle_order_is_enforced(make_plant, elbow1):
    p = make_plant()
    l0 = np.zeros(elbow1.M)
    assert p.state is Lifecycle.UNCONFIGURED
    assert p.read().result.code is Code.REFUSED_STATE
    assert p.write(l0).code is Code.REFUSED_STATE
    assert p.activate().code is Code.REFUSED_STATE
    assert p.configure().ok and p.state is Lifecycle.INACTIVE
    assert p.configure().code is Code.REFUSED_STATE
    assert p.read().result.ok, "an inactive plant can still be read"
    assert p.write(l0).code is Code.REFUSED_STATE, "commands are refused while inactive"
    assert p.advance().code is Code.REFUSED_STATE
    assert p.activate().ok and p.state is Lifecycle.ACTIVE
    assert p.activate().code is Code.REFUSED_STATE
    assert p.deactivate().ok and p.state is Lifecycle.INACTIVE
    assert p.write(l0).code is Code.REFUSED_STATE
    assert p.shutdown().ok and p.state is Lifecycle.FINALIZED
    assert p.read().result.code is Code.REFUSED_STATE
    assert p.shutdown().code is Code.REFUSED_STATE


def test_shutdown_from_active(make_plant):
    p = _active(make_plant)
    assert p.shutdown().ok and p.state is Lifecycle.FINALIZED


def test_reading_shapes_and_bounds(make_plant, elbow1):
    p = _active(make_plant)
    rr = p.read()
    assert rr.result.ok
    r = rr.reading
    assert r.tension_n.shape == (elbow1.M,) and r.length_mm.shape == (elbow1.M,)
    assert r.theta_rad is None or r.theta_rad.shape == (elbow1.D,)
    for arr in (r.tension_n, r.length_mm, r.theta_rad):
        assert arr is None or np.all(np.isfinite(arr))
    assert np.all(r.tension_n >= -1.0)
    assert np.all(r.tension_n <= elbow1.control.tension_max_n * 1.5)
    for th, (lo, hi) in zip(r.theta_rad, elbow1.joint_ranges_rad(), strict=True):
        assert lo - 0.2 <= th <= hi + 0.2


def test_bad_commands_are_invalid_and_not_applied(make_plant, elbow1):
    p = _active(make_plant)
    before = p.read().reading.length_mm
    assert p.write(np.zeros(elbow1.M + 1)).code is Code.INVALID
    bad = before.copy()
    bad[0] = np.nan
    assert p.write(bad).code is Code.INVALID
    assert p.advance().ok
    after = p.read().reading.length_mm
    assert np.allclose(before, after, atol=5.0), "a refused command moved the plant"


def test_time_advances_by_one_period(make_plant, elbow1):
    p = _active(make_plant)
    t0 = p.read().reading.t_ns
    for _ in range(3):
        assert p.write(p.read().reading.length_mm).ok
        assert p.advance().ok
    t1 = p.read().reading.t_ns
    assert t1 - t0 == pytest.approx(3 * elbow1.control.period_s * 1e9, abs=1e3)


def _run(p, n=20):
    out = []
    l0 = p.read().reading.length_mm
    for k in range(n):
        assert p.write(l0 - 0.2 * k).ok
        assert p.advance().ok
        r = p.read().reading
        out.append(np.concatenate([r.theta_rad, r.tension_n, r.length_mm]))
    return np.array(out)


def test_same_seed_same_run(make_plant):
    a = _run(_active(make_plant))
    b = _run(_active(make_plant))
    np.testing.assert_array_equal(a, b)


def test_length_offset_reinitialises_the_reading(make_plant, elbow1):
    p = _active(make_plant)
    number = elbow1.rupturable[0]
    i = elbow1.muscle_index(number)
    l_now = p.read().reading.length_mm[i]
    assert p.set_length_offset(number, l_now + 42.0).ok
    assert p.read().reading.length_mm[i] == pytest.approx(l_now + 42.0, abs=0.5)
    assert p.set_length_offset(999, 0.0).code is Code.INVALID
    assert p.set_length_offset(number, float("nan")).code is Code.INVALID


def test_sim_controls_rupture_a_drops_tension(make_plant, elbow1):
    p = _active(make_plant)
    assert isinstance(p, SimControls)
    number = elbow1.rupturable[0]
    i = elbow1.muscle_index(number)
    assert p.inject_rupture(number, "z").code is Code.INVALID
    assert p.inject_rupture(number, "a").ok
    l_cmd = p.read().reading.length_mm
    for _ in range(30):
        p.write(l_cmd)
        p.advance()
    assert p.read().reading.tension_n[i] < 1.0
    assert p.repair(number).ok
