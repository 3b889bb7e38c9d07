"""The numpy paths compute the same function as the torch reference (float32 tolerance)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rmae.net import MASKS, Adam, RmaeNet
from rmae.torch_ref import TorchRmae, as_tensor, norm, parts_loss
from rmae.zsearch import NormTerm, gradient, total

DIMS = [(1, 3), (5, 10)]


def _pair(D: int, M: int, seed: int) -> tuple[RmaeNet, TorchRmae]:
    net = RmaeNet.initialised(D, M, np.random.default_rng(seed))
    return net, TorchRmae.from_net(net)


@pytest.mark.parametrize(("D", "M"), DIMS)
def test_forward_and_masked_encoders_match(D: int, M: int) -> None:
    rng = np.random.default_rng(D)
    net, mod = _pair(D, M, 0)
    x = rng.normal(size=(17, net.n_in)).astype(np.float32)
    with torch.no_grad():
        ref = mod(as_tensor(x)).numpy()
    np.testing.assert_allclose(net.forward(x), ref, atol=2e-5)
    th = rng.normal(size=(9, D)).astype(np.float32)
    f = rng.normal(size=(9, M)).astype(np.float32)
    l = rng.normal(size=(9, M)).astype(np.float32)
    parts = {"i": (th, f), "ii": (f, l), "iii": (th, l)}
    for name, (a, c) in parts.items():
        with torch.no_grad():
            z_ref = mod.encode_variant(name, *map(as_tensor, (th, f, l))).numpy()
        np.testing.assert_allclose(net.encode_parts(name, a, c), z_ref, atol=2e-5)
        mask = np.tile(np.asarray(MASKS[name], np.float32), (9, 1))
        np.testing.assert_allclose(
            net.encode_input(net.make_input(th, f, l, mask)), z_ref, atol=2e-5
        )


@pytest.mark.parametrize(("D", "M"), DIMS)
def test_decoder_gradient_matches_autograd(D: int, M: int) -> None:
    rng = np.random.default_rng(7)
    net, mod = _pair(D, M, 1)
    P = 4
    z = rng.normal(size=(P, D + M)).astype(np.float32)
    G = rng.normal(size=(P, M, D)).astype(np.float32)
    tgt = rng.normal(size=(P, D)).astype(np.float32)
    mask = (rng.random(M) > 0.5).astype(np.float32)
    terms = [
        NormTerm(D, D + M, 1.0),
        NormTerm(0, D, 2.0, target=tgt),
        NormTerm(D, D + M, 0.5, target=tgt, mat=G),
        NormTerm(D, D + M, 3.0, mask=mask),
    ]
    h1, h2, out = net.decode_acts(z)
    g_np = net.decode_vjp(h1, h2, gradient(terms, out))
    zt = torch.tensor(z, requires_grad=True)
    o = mod.decode(zt)
    f = o[:, D : D + M]
    loss = (
        norm(f)
        + 2.0 * norm(o[:, :D] - as_tensor(tgt))
        + 0.5 * norm((f[:, None, :] @ as_tensor(G))[:, 0] - as_tensor(tgt))
        + 3.0 * norm(f * as_tensor(mask))
    )
    loss.sum().backward()
    np.testing.assert_allclose(
        total(terms, out[:, None, :])[:, 0], loss.detach().numpy(), rtol=1e-5, atol=1e-5
    )
    np.testing.assert_allclose(g_np, zt.grad.numpy(), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize(("D", "M"), DIMS)
def test_training_gradient_and_adam_match_torch(D: int, M: int) -> None:
    rng = np.random.default_rng(3)
    net, mod = _pair(D, M, 2)
    x = rng.normal(size=(12, net.n_in)).astype(np.float32)
    y = rng.normal(size=(12, net.n_out)).astype(np.float32)
    keep = (np.arange(M) % 2).astype(np.float32)
    w = np.array([1.0, 10.0, 100.0], np.float32)
    opt = torch.optim.Adam(mod.parameters(), lr=1e-3)
    adam = Adam(net.flat.size, lr=1e-3)
    for _ in range(3):
        opt.zero_grad()
        lt = parts_loss(mod(as_tensor(x)), as_tensor(y), D, M, (1.0, 10.0, 100.0), as_tensor(keep))
        lt.backward()
        loss, grad = net.loss_and_grad(x, y, w, keep)
        ref_grad = np.concatenate(
            [
                np.concatenate([m.weight.grad.numpy().T.ravel(), m.bias.grad.numpy()])
                for m in mod.linears()
            ]
        )
        assert loss == pytest.approx(float(lt.detach()), rel=1e-5)
        np.testing.assert_allclose(grad, ref_grad, rtol=1e-3, atol=2e-5 * np.abs(ref_grad).max())
        opt.step()
        adam.step(net.flat, grad)
    np.testing.assert_allclose(net.flat, mod.to_net().flat, atol=1e-6)


def test_training_gradient_buffers_are_reused_without_leaking_between_batch_sizes() -> None:
    rng = np.random.default_rng(5)
    net = RmaeNet.initialised(5, 10, rng)
    keep = (np.arange(10) % 3 > 0).astype(np.float32)
    w = np.array([1.0, 10.0, 100.0], np.float32)
    batches = [
        (rng.normal(size=(b, net.n_in)).astype(np.float32), rng.normal(size=(b, net.n_out)))
        for b in (7, 12, 7)
    ]
    grad = np.empty_like(net.flat)
    for x, y in batches:
        loss, g = net.loss_and_grad(x, y.astype(np.float32), w, keep, grad)
        fresh_loss, fresh = net.copy().loss_and_grad(x, y.astype(np.float32), w, keep)
        assert g is grad
        assert loss == fresh_loss
        np.testing.assert_array_equal(g, fresh)
