"""The same network in torch: used for the initial training and as the reference in tests.

``TorchRmae`` has the layers of rmae.net.RmaeNet; ``to_net``/``load_net`` copy weights between the
two (torch's Linear stores (out, in), the numpy path (in, out)).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from rmae.net import MASKS, NORM_EPS, RmaeNet, layer_sizes


class TorchRmae(nn.Module):
    def __init__(self, D: int, M: int) -> None:
        super().__init__()
        self.D, self.M = D, M
        sizes = layer_sizes(D, M)
        self.layers = nn.ModuleList(
            nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:], strict=True)
        )

    def linears(self) -> list[nn.Linear]:
        return [m for m in self.layers if isinstance(m, nn.Linear)]

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        for layer in list(self.layers)[:3]:
            x = torch.tanh(layer(x))
        return x

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        layers = list(self.layers)
        for layer in layers[3:5]:
            z = torch.tanh(layer(z))
        out: torch.Tensor = layers[5](z)
        return out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.decode(self.encode(x))

    def make_input(
        self, theta: torch.Tensor, f: torch.Tensor, l: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        return torch.cat([theta * mask[:, 0:1], f * mask[:, 1:2], l * mask[:, 2:3], mask], dim=1)

    def encode_variant(
        self, name: str, theta: torch.Tensor, f: torch.Tensor, l: torch.Tensor
    ) -> torch.Tensor:
        mask = torch.tensor(MASKS[name], dtype=theta.dtype).expand(theta.shape[0], 3)
        return self.encode(self.make_input(theta, f, l, mask))

    @classmethod
    def from_net(cls, net: RmaeNet) -> TorchRmae:
        mod = cls(net.D, net.M)
        with torch.no_grad():
            for lin, W, b in zip(mod.linears(), net.W, net.b, strict=True):
                lin.weight.copy_(torch.from_numpy(W.T.copy()))
                lin.bias.copy_(torch.from_numpy(b.copy()))
        return mod

    def to_net(self) -> RmaeNet:
        net = RmaeNet(self.D, self.M)
        self.load_into(net)
        return net

    def load_into(self, net: RmaeNet) -> None:
        with torch.no_grad():
            for lin, W, b in zip(self.linears(), net.W, net.b, strict=True):
                W[...] = lin.weight.detach().numpy().T
                b[...] = lin.bias.detach().numpy()
        net.changed()


def norm(x: torch.Tensor) -> torch.Tensor:
    """Row-wise L2 norm with the same epsilon as the numpy path."""
    n: torch.Tensor = torch.sqrt((x * x).sum(dim=-1) + NORM_EPS)
    return n


def parts_loss(
    out: torch.Tensor,
    target: torch.Tensor,
    D: int,
    M: int,
    w: tuple[float, float, float],
    l_keep: torch.Tensor | None = None,
) -> torch.Tensor:
    """Mean over rows of w_θ‖Δθ‖ + w_f‖Δf‖ + w_l‖l_keep⊗Δl‖ (L_initial, L_online, L'_online)."""
    diff = out - target
    dl = diff[:, D + M :] if l_keep is None else diff[:, D + M :] * l_keep
    per_row = w[0] * norm(diff[:, :D]) + w[1] * norm(diff[:, D : D + M]) + w[2] * norm(dl)
    return per_row.mean()


def as_tensor(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))
