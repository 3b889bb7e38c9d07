"""The excitation program of ``rmae gap record``: commands that vary posture, speed and load.

Several trajectories, each starting and ending at rest (the noise σ is estimated there, and a
trajectory is the unit of the held-out split). Inside one, the robot moves between random
postures with minimum-jerk profiles of random duration (slow and fast, both directions) and
holds each for a while; every move also picks a new co-contraction level per muscle, so the
tensions (the load on routes, loadcells and elastic elements) change independently of posture.

Commands are muscle lengths from the twin's wrapped route with the stretch of the wanted tension
and the stiffness loop's offset, f = f_bias + K (l - l_ref); the tensions are first corrected so
that they hold the link against gravity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot.geometry import GeometricModel
from schemas.robot import RobotSpec
from sim_plant.model import RouteProbe


@dataclass(frozen=True)
class ExcitationConfig:
    trajectories: int = 6
    moves_per_trajectory: int = 3
    hold_start_s: float = 1.0
    hold_s: tuple[float, float] = (0.6, 1.0)
    move_s: tuple[float, float] = (0.35, 1.8)
    range_fraction: float = 0.8  # postures drawn from this central part of each joint's range
    tension_n: tuple[float, float] = (25.0, 90.0)  # co-contraction levels
    tension_spread: float = 0.3  # per-muscle factor in [1 - s, 1 + s]


# ``gap record --program separate:A,B``: excitation aimed at what tells two look-alikes apart
# (``library.SEPARATE_BY``). Pairs that differ in inertia at the same gravity torque get fast
# moves, short holds and quick reversals over nearly the whole range; any other pair gets the
# default program stretched: more moves, a wider range and more spread in the tensions.
_FAST = ExcitationConfig(
    trajectories=6, moves_per_trajectory=6, hold_s=(0.25, 0.5), move_s=(0.2, 0.5),
    range_fraction=0.95,
)  # fmt: skip
_WIDE = ExcitationConfig(
    trajectories=8, moves_per_trajectory=4, move_s=(0.25, 2.0), range_fraction=0.95,
    tension_n=(20.0, 120.0), tension_spread=0.5,
)  # fmt: skip
_INERTIA = {"payload_mass", "link_length", "link_mass", "joint_damping", "sensor_delay"}


def separating_config(a: str, b: str) -> ExcitationConfig:
    """The excitation that separates effects ``a`` and ``b`` best of those the recorder has."""
    return _FAST if {a, b} <= _INERTIA else _WIDE


@dataclass
class Program:
    """Commands at the control period; ``starts`` are the frame indices where trajectories begin."""

    l_ref_mm: np.ndarray  # (frames, M)
    theta_plan_rad: np.ndarray  # (frames, D), the posture the commands aim at
    starts: list[int]
    period_s: float


def _min_jerk(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


class Excitation:
    """Turns postures and tensions into length commands for one robot."""

    def __init__(self, spec: RobotSpec, config: ExcitationConfig | None = None) -> None:
        self.spec = spec
        self.cfg = config or ExcitationConfig()
        self.probe = RouteProbe(spec)
        self.geo = GeometricModel(spec)
        self.origin_mm = np.array([m.length_origin_mm for m in spec.muscles])

    def _holding_tension(self, theta: np.ndarray, f_want: np.ndarray) -> np.ndarray:
        """Least change of ``f_want`` that balances gravity, kept above the bias tension."""
        G = self.probe.moment_jacobian(theta[None])[0]  # (M, D) mm/rad
        tau = self.geo.tau_ref_nm(theta[None])[0]
        # tau_ref + G^T f / 1000 = 0
        need = -1000.0 * tau - G.T @ f_want
        df = G @ np.linalg.lstsq(G.T @ G, need, rcond=None)[0]
        f_min = self.spec.control.f_bias_n + 3.0
        return np.asarray(np.maximum(f_want + df, f_min), dtype=float)

    def lengths_mm(self, theta: np.ndarray, tension_n: np.ndarray) -> np.ndarray:
        c = self.spec.control
        route = self.probe.route_lengths_mm(theta)
        l = route - self.origin_mm - self.geo.stretch_mm(tension_n)
        return np.asarray(l - (tension_n - c.f_bias_n) / c.k_stiff_n_per_mm, dtype=float)

    def _posture(self, rng: np.random.Generator) -> np.ndarray:
        lo, hi = np.array(self.spec.joint_ranges_rad()).T
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * self.cfg.range_fraction
        return np.asarray(rng.uniform(mid - half, mid + half), dtype=float)

    def _tension(self, rng: np.random.Generator) -> np.ndarray:
        level = rng.uniform(*self.cfg.tension_n)
        s = self.cfg.tension_spread
        return level * rng.uniform(1 - s, 1 + s, size=self.spec.M)

    def _frames(self, seconds: float) -> int:
        return max(2, int(round(seconds / self.spec.control.period_s)))

    def program(self, seed: int) -> Program:
        rng = np.random.default_rng(seed)
        cfg = self.cfg
        thetas: list[np.ndarray] = []
        tensions: list[np.ndarray] = []
        starts: list[int] = []
        for _ in range(cfg.trajectories):
            starts.append(len(thetas))
            q, f = self._posture(rng), self._tension(rng)
            thetas += [q] * self._frames(cfg.hold_start_s)
            tensions += [f] * self._frames(cfg.hold_start_s)
            for _m in range(cfg.moves_per_trajectory):
                q2, f2 = self._posture(rng), self._tension(rng)
                s = _min_jerk(self._frames(rng.uniform(*cfg.move_s)))[:, None]
                thetas += list(q + s * (q2 - q))
                tensions += list(f + s * (f2 - f))
                n_hold = self._frames(rng.uniform(*cfg.hold_s))
                thetas += [q2] * n_hold
                tensions += [f2] * n_hold
                q, f = q2, f2
        theta = np.array(thetas)
        want = np.array(tensions)
        held = np.array([self._holding_tension(t, w) for t, w in zip(theta, want, strict=True)])
        l_ref = self.lengths_mm(theta, held)
        return Program(self._rate_limited(l_ref), theta, starts, self.spec.control.period_s)

    def _rate_limited(self, l_ref: np.ndarray) -> np.ndarray:
        step = 0.9 * self.spec.control.length_rate_max_mm_per_s * self.spec.control.period_s
        out = l_ref.copy()
        for k in range(1, len(out)):
            out[k] = out[k - 1] + np.clip(out[k] - out[k - 1], -step, step)
        lo, hi = self.spec.control.length_range_mm
        return np.asarray(np.clip(out, lo, hi), dtype=float)
