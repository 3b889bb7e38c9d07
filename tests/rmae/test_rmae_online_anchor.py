"""OnlineParams.anchor: the extra row of every online update (zero, none, calibration)."""

from __future__ import annotations

import numpy as np
import pytest

from rmae import OnlineLearner, OnlineParams, RmaeInputError, RmaeModel
from tests.rmae import rmae_standin as standin

CAL = {"anchor_theta_rad": [0.6], "anchor_l_mm": [4.0, 5.0, -6.0]}


def _filled(model: RmaeModel, params: OnlineParams, r: object = None) -> OnlineLearner:
    lrn = OnlineLearner(model, params, r=r, seed=7)
    theta, f, l = standin.sample(11, np.random.default_rng(99))
    for i in range(11):
        lrn.add_sample(theta[i], f[i], l[i])
    return lrn


def test_default_is_the_papers_zero_row(fresh: RmaeModel) -> None:
    p = OnlineParams()
    assert p.anchor == "zero" and p.anchor_kind == "zero"
    rows = _filled(fresh, p).batch_rows()
    assert rows.shape == (12, 7) and np.all(rows[-1] == 0.0)


def test_zero_sample_false_and_none_drop_the_row(model: RmaeModel) -> None:
    a = _filled(model.copy(), OnlineParams(zero_sample=False))
    b = _filled(model.copy(), OnlineParams(anchor="none"))
    assert a.anchor_row is None and b.anchor_row is None
    ra, rb = a.batch_rows(), b.batch_rows()
    assert ra.shape == (11, 7) and np.array_equal(ra, rb)  # the same rows, the same rng draws
    assert np.array_equal(a.model.net.flat, b.model.net.flat)


def test_calibration_row_in_physical_units(fresh: RmaeModel) -> None:
    lrn = _filled(fresh, OnlineParams(anchor="calibration", **CAL))
    th, f, l = lrn.anchor_row  # type: ignore[misc]
    np.testing.assert_allclose(th, [0.6], atol=1e-6)
    np.testing.assert_allclose(f, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(l, [4.0, 5.0, -6.0], atol=1e-5)
    rows = lrn.batch_rows()
    assert rows.shape == (12, 7)
    np.testing.assert_allclose(rows[-1], [0.6, 0, 0, 0, 0.04, 0.05, -0.06], atol=1e-7)


def test_calibration_row_with_r_gets_the_substitution(fresh: RmaeModel) -> None:
    lrn = _filled(fresh, OnlineParams(anchor="calibration", **CAL), r=[1, 0, 1])
    last = lrn.batch_rows()[-1]
    assert last[5] != pytest.approx(0.05, abs=1e-3)  # l_2 from h_dec,l(h_enc,i(θ_cal, 0))
    pred = fresh.net.decode(fresh.net.encode_parts("i", last[None, :1], last[None, 1:4]))
    assert last[5] == pytest.approx(float(pred[0, 5]), abs=1e-6)
    np.testing.assert_allclose(last[[0, 1, 2, 3, 4, 6]], [0.6, 0, 0, 0, 0.04, -0.06], atol=1e-7)


def test_the_anchor_is_learned(model: RmaeModel) -> None:
    """Updates with the calibration row pull the model's l(θ_cal, f = 0) towards l_cal."""
    far = {"anchor_theta_rad": [0.6], "anchor_l_mm": [40.0, -40.0, 40.0]}

    def l_at_cal(params: OnlineParams) -> np.ndarray:
        lrn = _filled(model.copy(), params)
        for _ in range(30):
            lrn.update()
        net = lrn.model.net
        z = net.encode_parts("i", np.array([[0.6]], np.float32), np.zeros((1, 3), np.float32))
        return np.asarray(net.decode(z)[0, 4:] * 100.0)

    target = np.array(far["anchor_l_mm"])
    with_cal = np.abs(l_at_cal(OnlineParams(anchor="calibration", **far)) - target).mean()
    without = np.abs(l_at_cal(OnlineParams(anchor="none")) - target).mean()
    # 0.3–0.6 of the error without the row, by the CPU's float kernels that trained the fixture
    assert with_cal < 0.7 * without, (with_cal, without)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"anchor": "origin"},
        {"anchor": "calibration"},
        {"anchor": "calibration", "anchor_theta_rad": [0.6]},
        {"anchor": "none", **CAL},
        {"anchor": "calibration", "anchor_theta_rad": [np.nan], "anchor_l_mm": [0, 0, 0]},
        {"anchor": "calibration", "anchor_theta_rad": ["a"], "anchor_l_mm": [0, 0, 0]},
    ],
)
def test_bad_anchor_settings_are_refused(kwargs: dict) -> None:
    with pytest.raises(RmaeInputError):
        OnlineParams(**kwargs)


def test_anchor_of_the_wrong_size_is_refused(fresh: RmaeModel) -> None:
    bad = OnlineParams(anchor="calibration", anchor_theta_rad=[0.6], anchor_l_mm=[1.0, 2.0])
    with pytest.raises(RmaeInputError, match="anchor_l_mm"):
        OnlineLearner(fresh, bad)


def test_params_stay_hashable_with_array_input() -> None:
    a = OnlineParams(anchor="calibration", anchor_theta_rad=np.array([0.6]), anchor_l_mm=(1, 2, 3))
    b = OnlineParams(anchor="calibration", anchor_theta_rad=(0.6,), anchor_l_mm=[1.0, 2.0, 3.0])
    assert a.anchor_l_mm == (1.0, 2.0, 3.0) and a == b and hash(a) == hash(b)
