"""Initial training of RMAE from a geometric model (torch, Adam, best-test-loss epoch kept).

``sampler(n, rng) -> (theta_rad (n, D), f_n (n, M), l_mm (n, M))`` provides samples, e.g.
robot.geometry.GeometricModel(spec).sample. Each sample gets one of the masks (i), (ii), (iii)
at random (drawn anew every epoch); the loss is L_initial = w_θ‖Δθ‖ + w_f‖Δf‖ + w_l‖Δl‖ in network
units, averaged over the batch. Two backends compute the same steps: ``torch`` (the reference)
and ``numpy`` (rmae.net's analytic gradients and Adam, tested equal to torch; about 3x faster on
this small network, so it is the default). The paper's "number of batches N_init_batch = 100"
is read as the minibatch size (Chainer's ``batchsize``): the ``n_samples`` data set is cut into
minibatches of 100 samples per Adam step, for N_init_epoch = 100 epochs. The test set sees all
three masks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm import tqdm

from rmae import units, validate
from rmae.errors import RmaeInputError
from rmae.model import RmaeModel
from rmae.net import MASK_TABLE, Adam, RmaeNet
from rmae.params import InitParams
from rmae.threads import single_threaded
from rmae.torch_ref import TorchRmae, as_tensor, parts_loss

_INITPARAMS = InitParams()

Sampler = Callable[[int, np.random.Generator], tuple[np.ndarray, np.ndarray, np.ndarray]]
Progress = Callable[[int, int, float, float], None]  # epoch, epochs, train loss, test loss


@dataclass
class TrainReport:
    train_loss: list[float] = field(default_factory=list)
    test_loss: list[float] = field(default_factory=list)
    best_epoch: int = -1
    # RMSE per part (θ, f, l) on the test set in network units, over all masks / per mask
    errors: dict[str, float] = field(default_factory=dict)
    errors_by_mask: dict[str, dict[str, float]] = field(default_factory=dict)


def sample_net(sampler: Sampler, n: int, D: int, M: int, rng: np.random.Generator) -> np.ndarray:
    """n validated samples as (n, D+2M) float32 rows in network units."""
    theta, f, l = sampler(n, rng)
    th, _ = validate.batch("sampler theta_rad", theta, D)
    ff, _ = validate.batch("sampler f_n", f, M)
    ll, _ = validate.batch("sampler l_mm", l, M)
    if not th.shape[0] == ff.shape[0] == ll.shape[0] == n:
        raise RmaeInputError(
            f"sampler returned {th.shape[0]}/{ff.shape[0]}/{ll.shape[0]} rows, asked for {n}"
        )
    return np.concatenate(units.state_to_net(th, ff, ll), axis=1).astype(np.float32)


def masked_inputs(y: torch.Tensor, mask: torch.Tensor, D: int, M: int) -> torch.Tensor:
    per_col = torch.cat(
        [mask[:, 0:1].expand(-1, D), mask[:, 1:2].expand(-1, M), mask[:, 2:3].expand(-1, M)], dim=1
    )
    return torch.cat([y * per_col, mask], dim=1)


def part_rmse(out: torch.Tensor, y: torch.Tensor, D: int, M: int) -> dict[str, float]:
    d = (out - y).detach().numpy()
    parts = {"theta": d[:, :D], "f": d[:, D : D + M], "l": d[:, D + M :]}
    return {k: float(np.sqrt(np.mean(v * v))) for k, v in parts.items()}


def evaluate(
    mod: TorchRmae, y: torch.Tensor, w: tuple[float, float, float]
) -> tuple[float, dict[str, float], dict[str, dict[str, float]]]:
    """Test loss and per-part RMSE with every mask applied to every sample."""
    D, M = mod.D, mod.M
    losses, by_mask, outs = [], {}, []
    with torch.no_grad():
        for name, m in zip(("i", "ii", "iii"), MASK_TABLE, strict=True):
            mask = torch.from_numpy(m).expand(y.shape[0], 3)
            out = mod(masked_inputs(y, mask, D, M))
            losses.append(float(parts_loss(out, y, D, M, w)))
            by_mask[name] = part_rmse(out, y, D, M)
            outs.append(out)
    allout = torch.cat(outs)
    return float(np.mean(losses)), part_rmse(allout, y.repeat(3, 1), D, M), by_mask


def train_initial(
    robot: str,
    D: int,
    M: int,
    sampler: Sampler,
    params: InitParams = _INITPARAMS,
    seed: int = 0,
    progress: Progress | None = None,
    show_bar: bool = True,
) -> tuple[RmaeModel, TrainReport]:
    """A model trained from ``sampler``; the epoch with the lowest test loss is returned."""
    rng = np.random.default_rng(seed)
    n_test = max(1, int(params.n_samples * params.test_fraction))
    n_train = validate.count("n_samples", params.n_samples - n_test)
    data = sample_net(sampler, n_train + n_test, D, M, rng)
    y_train, y_test = torch.from_numpy(data[:n_train]), torch.from_numpy(data[n_train:])
    w = (params.weights.w_theta, params.weights.w_f, params.weights.w_l)
    if params.backend not in ("numpy", "torch"):
        raise RmaeInputError(f"backend must be 'numpy' or 'torch', got {params.backend!r}")
    model = RmaeModel.new(robot, D, M, seed)
    mod = TorchRmae.from_net(model.net)
    opt = torch.optim.Adam(mod.parameters(), lr=params.lr, fused=True)
    adam = Adam(model.net.flat.size, lr=params.lr)
    report = TrainReport()
    best = (np.inf, mod.to_net())
    decay = (params.lr_final / params.lr) ** (1.0 / max(1, params.epochs - 1))
    with single_threaded():  # a net this small runs fastest on one thread
        bar = tqdm(
            range(params.epochs),
            desc=f"RMAE initial training ({robot})",
            disable=not show_bar,
            leave=False,
        )
        for epoch in bar:
            lr = params.lr * decay**epoch
            if params.backend == "numpy":
                adam.lr = lr
                train = _epoch_numpy(model.net, adam, data[:n_train], rng, params.batch_size, w)
                mod = TorchRmae.from_net(model.net)
            else:
                for group in opt.param_groups:
                    group["lr"] = lr
                train = _epoch(mod, opt, y_train, rng, params.batch_size, w)
            test, errors, by_mask = evaluate(mod, y_test, w)
            report.train_loss.append(train)
            report.test_loss.append(test)
            if test < best[0]:
                best = (test, mod.to_net())
                report.best_epoch, report.errors, report.errors_by_mask = epoch, errors, by_mask
            bar.set_postfix(train=f"{train:.4f}", test=f"{test:.4f}")
            if progress is not None:
                progress(epoch + 1, params.epochs, train, test)
    model.net = best[1]
    model.net.changed()
    model.info = {
        "trained": "initial",
        "best_epoch": report.best_epoch,
        "test_loss": float(best[0]),
        "errors": report.errors,
    }
    return model, report


def _epoch_numpy(
    net: RmaeNet,
    adam: Adam,
    y: np.ndarray,
    rng: np.random.Generator,
    batch_size: int,
    w: tuple[float, float, float],
) -> float:
    """The same epoch as ``_epoch`` on the numpy path (same function, ~3x faster here)."""
    n, D, M = y.shape[0], net.D, net.M
    perm = rng.permutation(n)
    masks = MASK_TABLE[rng.integers(0, 3, n)]
    ys = y[perm]
    xs = net.make_input(ys[:, :D], ys[:, D : D + M], ys[:, D + M :], masks)
    wv = np.asarray(w, dtype=np.float32)
    keep = np.ones(M, dtype=np.float32)
    total = 0.0
    for lo in range(0, n, batch_size):
        xb, yb = xs[lo : lo + batch_size], ys[lo : lo + batch_size]
        loss, grad = net.loss_and_grad(xb, yb, wv, keep)
        adam.step(net.flat, grad)
        total += loss * xb.shape[0]
    net.changed()
    return float(total / n)


def _epoch(
    mod: TorchRmae,
    opt: torch.optim.Optimizer,
    y: torch.Tensor,
    rng: np.random.Generator,
    batch_size: int,
    w: tuple[float, float, float],
) -> float:
    n = y.shape[0]
    D, M = mod.D, mod.M
    perm = torch.from_numpy(rng.permutation(n))
    masks = as_tensor(MASK_TABLE[rng.integers(0, 3, n)])
    ys = y[perm]
    xs = masked_inputs(ys, masks, D, M)
    total = 0.0
    for lo in range(0, n, batch_size):
        xb, yb = xs[lo : lo + batch_size], ys[lo : lo + batch_size]
        opt.zero_grad(set_to_none=True)
        loss = parts_loss(mod(xb), yb, D, M, w)
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
        total += float(loss.detach()) * xb.shape[0]
    return total / n
