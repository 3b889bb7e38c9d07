"""The z-search's fast pieces against their reference forms, and its early stop is exact."""

from __future__ import annotations

import numpy as np
import pytest

from rmae import zsearch
from rmae.net import RmaeNet
from rmae.zsearch import FoldedLoss, NormTerm, gradient, residual_jacobian_t, search, total

DIMS = [(1, 3), (5, 10)]


def _problem(D: int, M: int, P: int, seed: int) -> tuple[RmaeNet, np.ndarray, list[NormTerm]]:
    rng = np.random.default_rng(seed)
    net = RmaeNet.initialised(D, M, rng)
    z = rng.normal(scale=0.5, size=(P, D + M)).astype(np.float32)
    G = rng.normal(size=(P, M, D)).astype(np.float32)
    tgt = rng.normal(size=(P, D)).astype(np.float32)
    f_tgt = rng.normal(size=(P, M)).astype(np.float32)
    terms = [
        NormTerm(D, D + M, 1.0),
        NormTerm(0, D, 2.0, target=tgt),
        NormTerm(D, D + M, 0.5, target=tgt, mat=G),
        NormTerm(D, D + M, 3.0, mask=(rng.random(M) > 0.5).astype(np.float32)),
        NormTerm(D + M, D + 2 * M, 0.7, target=f_tgt, mask=rng.random((P, M)) > 0.3),
    ]
    return net, z, terms


@pytest.mark.parametrize(("D", "M"), DIMS)
def test_folded_loss_gradient_and_jacobian_match_the_reference(D: int, M: int) -> None:
    P = 4
    net, z, terms = _problem(D, M, P, seed=D)
    h1, h2, out = net.decode_acts(z)
    loss = FoldedLoss(terms, net.W[5], net.b[5], P)
    R = loss.residual(h2[:, None, :])[:, 0, :]
    n = loss.norms(R)
    np.testing.assert_allclose(n @ loss.w, total(terms, out[:, None, :])[:, 0], rtol=2e-5)
    JT = residual_jacobian_t(net, h1, h2, loss.A)
    g = (JT * loss.irls_weights(n)[:, None, :]) @ R[:, :, None]
    g_ref = net.decode_vjp(h1, h2, gradient(terms, out))
    np.testing.assert_allclose(g[:, :, 0], g_ref, rtol=1e-4, atol=1e-5)
    eps = 1e-3  # JT against central differences of the residual in z
    for k in range(D + M):
        dz = np.zeros_like(z)
        dz[:, k] = eps
        up = loss.residual(net.decode_acts(z + dz)[1][:, None, :])[:, 0, :]
        down = loss.residual(net.decode_acts(z - dz)[1][:, None, :])[:, 0, :]
        np.testing.assert_allclose(JT[:, k, :], (up - down) / (2 * eps), atol=3e-3)


@pytest.mark.parametrize("P", [1, 3, 12])
def test_gauss_newton_step_solves_the_damped_system(P: int) -> None:
    rng = np.random.default_rng(P)
    nz, Q = 6, 9
    JT = rng.normal(size=(P, nz, Q)).astype(np.float32)
    JA = JT * rng.random((P, 1, Q)).astype(np.float32)
    g = rng.normal(size=(P, nz)).astype(np.float32)
    step = zsearch._gn_step(JA, JT, g, 1e-3)
    H = (JA @ np.swapaxes(JT, 1, 2)).astype(np.float64)
    lam = 1e-3 * np.trace(H, axis1=1, axis2=2) / nz + 1e-12
    ref = -np.linalg.solve(H + lam[:, None, None] * np.eye(nz), g[:, :, None].astype(np.float64))
    # H is formed in float32 (one rounding per entry), the solve in float64
    np.testing.assert_allclose(step, ref[:, :, 0], rtol=2e-5, atol=1e-6)


def test_early_stop_returns_what_every_epoch_would(monkeypatch: pytest.MonkeyPatch) -> None:
    net, z0, terms = _problem(5, 10, 1, seed=3)
    fired = []

    def counting(*args: object) -> bool:
        hit = real(*args)  # type: ignore[arg-type]
        fired.append(hit)
        return hit

    real = zsearch._unchanged
    results = []
    for start in range(12):  # a few starting points; the stop fires on some of them
        z = z0 + np.float32(0.1 * start)
        monkeypatch.setattr(zsearch, "_unchanged", counting)
        early = search(net, z, terms)
        monkeypatch.setattr(zsearch, "_unchanged", lambda *a: False)
        full = search(net, z, terms)
        results.append((early, full))
    assert any(fired), "no start stalled: the test did not exercise the early stop"
    for early, full in results:
        np.testing.assert_array_equal(early.z, full.z)
        np.testing.assert_array_equal(early.out, full.out)
        np.testing.assert_array_equal(early.loss, full.loss)
