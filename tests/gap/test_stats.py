"""Gap statistics on synthetic arrays with known noise."""

import numpy as np
import pytest

from sim_plant.gap.stats import (
    GapDataError,
    bic,
    chi2n,
    localise,
    pooled_chi2n,
    rest_mask,
    rmse,
    sigma_at_rest,
)


def _command(rng: np.random.Generator) -> np.ndarray:
    hold = np.ones((200, 2))
    move = np.cumsum(rng.normal(size=(300, 2)), axis=0)
    return np.vstack([hold, move, hold * 3.0, move[::-1]])


def test_rest_mask_finds_holds_after_settling() -> None:
    cmd = _command(np.random.default_rng(0))
    mask = rest_mask(cmd, min_frames=20, settle_frames=30)
    assert not mask[:31].any()
    assert mask[31:200].all()
    assert not mask[201:500].any()
    assert mask[531:700].all()


def test_rest_mask_ignores_short_pauses() -> None:
    cmd = np.vstack([np.zeros((40, 1)), np.arange(40.0)[:, None]])
    assert not rest_mask(cmd, min_frames=20, settle_frames=30).any()


def test_sigma_at_rest_recovers_noise_despite_slow_drift() -> None:
    rng = np.random.default_rng(1)
    n = 4000
    truth = np.linspace(0.0, 0.5, n)[:, None] * np.ones((1, 3))
    sigma = np.array([0.01, 0.5, 2.0])
    y = truth + rng.normal(size=(n, 3)) * sigma
    est = sigma_at_rest(y, np.ones(n, dtype=bool))
    np.testing.assert_allclose(est, sigma, rtol=0.06)


def test_sigma_needs_rest() -> None:
    with pytest.raises(GapDataError, match="rest"):
        sigma_at_rest(np.zeros((50, 2)), np.zeros(50, dtype=bool))


def test_chi2n_is_one_at_the_noise_floor_and_rmse_physical() -> None:
    rng = np.random.default_rng(2)
    sigma = np.array([0.1, 3.0])
    r = rng.normal(size=(20000, 2)) * sigma
    np.testing.assert_allclose(chi2n(r, sigma), [1.0, 1.0], atol=0.03)
    np.testing.assert_allclose(rmse(r), sigma, rtol=0.02)
    assert pooled_chi2n(r + [0.0, 6.0], sigma) == pytest.approx((1 + 5) / 2, rel=0.03)


def test_bic_penalises_parameters() -> None:
    assert bic(100.0, 2, 1000) - bic(100.0, 1, 1000) == pytest.approx(np.log(1000))
    with pytest.raises(GapDataError):
        bic(1.0, 1, 0)


def test_localise_names_the_channel_and_the_velocity_sign() -> None:
    rng = np.random.default_rng(3)
    t = np.linspace(0, 20, 4000)
    theta = np.sin(t)[:, None]
    dq = np.gradient(theta[:, 0])
    res = rng.normal(size=(4000, 3))
    res[:, 1] += 4.0 * np.sign(dq) * (dq > 0)
    out = localise(res, np.ones(3), ["a", "b", "c"], theta, np.ones((4000, 2)))
    worst = out["worst_channels"][0]
    assert worst["channel"] == "b"
    assert worst["by_velocity_sign"]["positive"] > 10 * worst["by_velocity_sign"]["negative"]


def test_noise_floor_is_the_spread_that_the_sigma_estimate_gives_chi2n() -> None:
    # σ estimated at rest from n pairs, then χ²/N of fresh noise with it: its spread over many
    # recordings is what noise_floor predicts, and noise alone seldom ends above the floor
    from sim_plant.gap.stats import noise_floor, rest_pairs

    rng = np.random.default_rng(3)
    n, C, reps = 400, 5, 300
    mask = np.ones(n + 1, dtype=bool)
    assert rest_pairs(mask) == n
    scores = []
    for _ in range(reps):
        sig = sigma_at_rest(rng.normal(size=(n + 1, C)), mask)
        scores.append(chi2n(rng.normal(size=(4000, C)), sig).mean())
    sd = noise_floor(n, C, z=1.0) - 1.0
    assert abs(np.std(scores) / sd - 1.0) < 0.12
    assert np.mean(np.array(scores) > noise_floor(n, C)) < 0.02
    # more rest frames or more channels: a tighter floor
    assert noise_floor(4 * n, C) - 1 == pytest.approx((noise_floor(n, C) - 1) / 2)
    assert noise_floor(n, 4 * C) < noise_floor(n, C)
    with pytest.raises(GapDataError, match="rest pairs"):
        noise_floor(0, C)
