"""The z-search's fast pieces against their reference forms, and its early stop is exact."""

from __future__ import annotations

import numpy as np
import pytest

from rmae import zsearch
from rmae.net import RmaeNet
from rmae.params import ZSearchParams
from rmae.zsearch import FoldedLoss, NormTerm, gradient, residual_jacobian_t, search, total

DIMS = [(1, 3), (5, 10)]


def _problem(D: int, M: int, P: int, seed: int) -> tuple[RmaeNet, np.ndarray, list[NormTerm]]:
    """Random terms whose targets the decoder reaches at a z near the start (as in use)."""
    rng = np.random.default_rng(seed)
    net = RmaeNet.initialised(D, M, rng)
    z = rng.normal(scale=0.5, size=(P, D + M)).astype(np.float32)
    near = net.decode(z + rng.normal(scale=0.3, size=z.shape).astype(np.float32))
    G = rng.normal(scale=0.3, size=(P, M, D)).astype(np.float32)
    tgt = near[:, :D]
    f_tgt = near[:, D + M :]
    terms = [
        NormTerm(D, D + M, 1.0),
        NormTerm(0, D, 2.0, target=tgt),
        NormTerm(D, D + M, 0.5, target=tgt, mat=G),
        NormTerm(D, D + M, 3.0, mask=(rng.random(M) > 0.5).astype(np.float32)),
        NormTerm(D + M, D + 2 * M, 0.7, target=f_tgt, mask=rng.random((P, M)) > 0.3),
        # a one-sided bound through the middle of the outputs: some entries active, some not
        NormTerm(D, D + M, 2.0, target=near[:, D : D + M], below_only=True),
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
    JT = loss.inactive_t(residual_jacobian_t(net, h1, h2, loss.A), R)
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
    rng = np.random.default_rng(3)
    net = RmaeNet.initialised(5, 10, rng)
    z0 = rng.normal(scale=0.5, size=(1, 15)).astype(np.float32)
    fired = []

    def counting(*args: object) -> bool:
        hit = real(*args)  # type: ignore[arg-type]
        fired.append(hit)
        return hit

    real = zsearch._unchanged
    results = []
    for k in range(12):  # targets from ever farther z: the near ones stall within ten epochs
        near = net.decode(z0 + np.float32(0.05 * k) * rng.normal(size=z0.shape).astype(np.float32))
        terms = [
            NormTerm(0, 5, 1.0, target=near[:, :5]),
            NormTerm(5, 15, 1.0, target=near[:, 5:15]),
            NormTerm(15, 25, 0.1, target=near[:, 15:]),
        ]
        monkeypatch.setattr(zsearch, "_unchanged", counting)
        early = search(net, z0, terms)
        monkeypatch.setattr(zsearch, "_unchanged", lambda *a: False)
        full = search(net, z0, terms)
        results.append((early, full))
    assert any(fired), "no start stalled: the test did not exercise the early stop"
    for early, full in results:
        np.testing.assert_array_equal(early.z, full.z)
        np.testing.assert_array_equal(early.out, full.out)
        np.testing.assert_array_equal(early.loss, full.loss)


@pytest.mark.parametrize(("D", "M"), DIMS)
@pytest.mark.parametrize("epochs", [1, 3])
def test_one_problem_path_matches_the_batched_loop(D: int, M: int, epochs: int) -> None:
    # few epochs: further on, float32 rounding may flip a near-tie between two candidates
    net, z, terms = _problem(D, M, 3, seed=10 + D)
    params = ZSearchParams(epochs=epochs)
    batch = search(net, z, terms, params)
    for p in range(3):
        one_terms = [
            NormTerm(
                t.lo,
                t.hi,
                t.weight,
                target=None if t.target is None else t.target[p : p + 1],
                mask=t.mask if t.mask is None or t.mask.ndim == 1 else t.mask[p : p + 1],
                mat=None if t.mat is None else t.mat[p : p + 1],
                below_only=t.below_only,
            )
            for t in terms
        ]
        one = search(net, z[p : p + 1], one_terms, params)
        np.testing.assert_allclose(one.z[0], batch.z[p], atol=2e-5)
        np.testing.assert_allclose(one.out[0], batch.out[p], atol=2e-5)
        np.testing.assert_allclose(one.loss[0], batch.loss[p], rtol=1e-5)
        np.testing.assert_allclose(one.loss_start[0], batch.loss_start[p], rtol=1e-6)
        assert one.loss[0] <= one.loss_start[0]


def test_a_one_sided_term_counts_only_entries_below_its_target() -> None:
    net, z, _ = _problem(1, 3, 2, seed=5)
    out = net.decode(z)
    f = out[:, 1:4]
    # the folded loss recomputes the output from h2 through W5 (another summation order than
    # decode's on some BLAS kernels), so no entry sits exactly on its target: one above by 0.1,
    # one above by 0.01, one below by 0.1
    bound = NormTerm(1, 4, 1.0, target=f + np.float32([-0.1, -0.01, 0.1]), below_only=True)
    res = bound.residual(out[:, None, :])[:, 0, :]
    np.testing.assert_allclose(res, np.broadcast_to([0.0, 0.0, -0.1], res.shape), atol=1e-6)
    loss = FoldedLoss([bound], net.W[5], net.b[5], 2)
    h1, h2, _ = net.decode_acts(z)
    R = loss.residual(h2[:, None, :])[:, 0, :]
    JT = loss.inactive_t(residual_jacobian_t(net, h1, h2, loss.A), R)
    # the entries above their target give the Gauss-Newton system nothing
    assert not JT[:, :, :2].any() and JT[:, :, 2].any()
    # the search lifts the entry under its target and leaves the others free
    found = search(net, z, [bound])
    assert found.loss.max() < 0.5 * loss.norms(R).max()
