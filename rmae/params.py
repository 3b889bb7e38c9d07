"""The paper's constants: one frozen dataclass per algorithm, the paper's values as defaults."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmae.errors import RmaeInputError


@dataclass(frozen=True)
class PartWeights:
    """w_θ, w_f, w_l of L_initial / L_online."""

    w_theta: float = 1.0
    w_f: float = 10.0
    w_l: float = 100.0


@dataclass(frozen=True)
class InitParams:
    """Initial training. ``batch_size`` is N_init_batch (see rmae.training for why)."""

    batch_size: int = 100
    epochs: int = 100
    n_samples: int = 40000
    test_fraction: float = 0.1
    # The paper leaves the step size open ("various values were tried"); a geometric decay from
    # lr to lr_final over the epochs reaches the paper's ~0.01 target where a constant step
    # stalls (docs/system.md, "Measured behind the defaults")
    lr: float = 3e-3
    lr_final: float = 3e-5
    backend: str = "numpy"
    weights: PartWeights = PartWeights()


# how the controller treats tensions below f_bias (ControlParams.tension_floor)
TENSION_FLOORS = ("zero", "bias")

# a bound on the planned tensions (ControlParams.tension_bound)
TENSION_BOUNDS = ("none", "bias")

# where method A' starts its z-search (EstimateParams.a_prime_start)
A_PRIME_STARTS = ("reading", "substituted")

# the extra row of every online update (OnlineParams.anchor)
ANCHORS = ("zero", "none", "calibration")


@dataclass(frozen=True)
class OnlineParams:
    """Online learning; thresholds decide when a frame becomes a training sample."""

    n_thre: int = 10
    n_data: int = 10
    batch_size: int = 10
    epochs: int = 10
    # Adam's step size; the paper gives none (1e-3 is Adam's own default; experiments/README
    # compares others)
    lr: float = 1e-3
    weights: PartWeights = PartWeights()
    # The paper adds one (θ, f, l) = (0, 0, 0) row per update. That row is a physical state only
    # when the length encoders read 0 at θ = 0 with slack wires (the paper's calibration); on a
    # robot zeroed elsewhere it teaches a state tens of mm off at weight w_l = 100 (docs/system.md
    # for elbow1), so it can be switched off.
    zero_sample: bool = True
    # The extra row of every update: "zero" the paper's (0, 0, 0) row (dropped when zero_sample
    # is False), "none" no extra row, "calibration" the robot's own calibration state
    # (anchor_theta_rad, f = 0, anchor_l_mm): the posture where its encoders were zeroed and what
    # they read there with slack wires. The caller knows the robot and supplies both.
    anchor: str = "zero"
    anchor_theta_rad: tuple[float, ...] = ()
    anchor_l_mm: tuple[float, ...] = ()
    # a sample is taken when θ or f moved this far (max over components) from the last sample
    theta_thre_rad: float = 0.03
    f_thre_n: float = 10.0
    # "stationary": over the last ``still_frames`` frames θ and l varied less than these
    still_frames: int = 20
    still_theta_rad: float = 0.01  # well above encoder noise (σ ~1e-3 rad gives ~4e-3 ptp)
    still_l_mm: float = 1.0
    max_samples: int = 10000

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lr) and 0.0 < self.lr <= 1.0):
            raise RmaeInputError(f"lr must be in (0, 1], got {self.lr!r}")
        if min(self.n_thre, self.n_data, self.batch_size, self.epochs) < 1:
            raise RmaeInputError("n_thre, n_data, batch_size and epochs must be at least 1")
        if self.n_data > self.n_thre:
            raise RmaeInputError("n_data must be <= n_thre (paper: N_data <= N_thre)")
        if self.anchor not in ANCHORS:
            raise RmaeInputError(f"anchor must be one of {ANCHORS}, got {self.anchor!r}")
        for name in ("anchor_theta_rad", "anchor_l_mm"):
            object.__setattr__(self, name, _finite_tuple(name, getattr(self, name)))
        given = bool(self.anchor_theta_rad) or bool(self.anchor_l_mm)
        if self.anchor == "calibration" and not (self.anchor_theta_rad and self.anchor_l_mm):
            raise RmaeInputError("anchor 'calibration' needs anchor_theta_rad and anchor_l_mm")
        if self.anchor != "calibration" and given:
            raise RmaeInputError(f"anchor {self.anchor!r} takes no anchor_theta_rad/anchor_l_mm")

    @property
    def anchor_kind(self) -> str:
        """The extra row actually used: "zero", "none" or "calibration"."""
        if self.anchor == "zero" and not self.zero_sample:
            return "none"
        return self.anchor


def _finite_tuple(name: str, values: object) -> tuple[float, ...]:
    """An array-like of finite floats as a tuple (keeps the frozen params hashable)."""
    try:
        out = tuple(float(v) for v in np.asarray(values, dtype=float).reshape(-1))
    except (TypeError, ValueError) as exc:
        raise RmaeInputError(f"{name}: not an array of numbers ({exc})") from None
    if not all(np.isfinite(out)):
        raise RmaeInputError(f"{name}: values must be finite, got {out}")
    return out


@dataclass(frozen=True)
class ZSearchParams:
    """The latent z-update loop shared by controller, estimator A' and the offset re-init."""

    epochs: int = 10
    n_batch: int = 10
    gamma_max: float = 0.5
    # extra candidates along the Gauss-Newton step (see rmae.zsearch for why); off = the paper's
    gauss_newton: bool = True
    gn_scales: tuple[float, ...] = (1.0, 0.5, 0.25)
    gn_damping: float = 1e-3


ZSEARCH_DEFAULT = ZSearchParams()


@dataclass(frozen=True)
class ControlParams:
    w1: float = 1.0
    w2: float = 1.0
    w3: float = 0.01
    w4: float = 10.0
    dtheta_rad: float = 0.01  # Δθ of the finite-difference muscle Jacobian
    # "zero": w1‖f‖ as in the paper; "bias": w1‖f − f_bias‖. Stiffness control never holds less
    # than f_bias, and once online learning has only seen f ≥ f_bias the network extrapolates
    # ‖f‖ → 0 into negative tensions, which cannot be sent (docs/system.md)
    tension_floor: str = "zero"
    # "none": the paper's L_control. "bias": + w_bound‖min(0, f − f_bias)‖ over the intact
    # muscles, a one-sided bound that keeps the plan where stiffness control can hold it while
    # w1‖f‖ stays the paper's (a plan under f_bias is torque-balanced but cannot be sent)
    tension_bound: str = "none"
    w_bound: float = 10.0
    search: ZSearchParams = ZSEARCH_DEFAULT

    def __post_init__(self) -> None:
        if self.tension_floor not in TENSION_FLOORS:
            raise ValueError(
                f"tension_floor must be one of {TENSION_FLOORS}, got {self.tension_floor!r}"
            )
        if self.tension_bound not in TENSION_BOUNDS:
            raise ValueError(
                f"tension_bound must be one of {TENSION_BOUNDS}, got {self.tension_bound!r}"
            )


@dataclass(frozen=True)
class EstimateParams:
    w5: float = 10.0
    w6: float = 1.0
    w7: float = 1.0
    search: ZSearchParams = ZSEARCH_DEFAULT
    # where A' starts its z-search. "reading": z = h_enc,ii(f_cur, l_cur), the paper's start.
    # "substituted": the ruptured muscles' f set to 0 and l predicted from the previous estimate,
    # as method A does. A cut wire's motor winds to its over-wind stop, and from that reading the
    # search can end in another basin (docs/system.md compares the two starts).
    a_prime_start: str = "reading"
    # while nothing is ruptured, method A' once per this much plant time and method A (then
    # the plain estimate) on the frames between (the paper runs A at ≥ 100 Hz, A' at ≤ 10 Hz);
    # 0 runs A' on every frame, as every frame gets it once a muscle is ruptured
    a_prime_period_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.a_prime_period_s >= 0.0:
            raise ValueError(f"a_prime_period_s must be ≥ 0, got {self.a_prime_period_s!r}")
        if self.a_prime_start not in A_PRIME_STARTS:
            raise ValueError(
                f"a_prime_start must be one of {A_PRIME_STARTS}, got {self.a_prime_start!r}"
            )


@dataclass(frozen=True)
class DetectParams:
    """``sigma_floor_*`` regularise Σ_e: Σ + diag(σ_f², σ_l²) in network units (see detector)."""

    n_data: int = 50
    c_thre: float = 30.0
    min_samples: int = 50
    sigma_floor_f_n: float = 0.5
    sigma_floor_l_mm: float = 0.5
    # on an alarm, find the one muscle whose exclusion makes the others consistent (see detector)
    isolate: bool = True
    # a sample whose d_j exceeds gate_frac · c_thre is not absorbed into the anomaly model (see
    # detector); None takes every sample, as the paper does
    gate_frac: float | None = 0.5


@dataclass(frozen=True)
class VerifyParams:
    dl_pull_mm: float = 10.0
    df_thre_n: float = 10.0
    dl_thre_mm: float = 30.0
    dl_max_mm: float = 100.0
    settle_frames: int = 100  # frames to wait for the tension rise before calling it (a)
    # Beyond the paper: before pulling, wait (at most wind_in_frames) until the muscle's length
    # moved less than wind_in_still_mm over wind_in_window frames. A wire whose end came off
    # goes slack and its motor winds the slack in under f_bias; pulled while still slack it
    # shows no tension and reads (a); how long the winding takes: docs/system.md.
    # 0 pulls at once, as the paper does.
    wind_in_frames: int = 300
    wind_in_window: int = 10
    wind_in_still_mm: float = 0.5
    # after the flagged muscles, the other intact muscles with d_j > backup_ratio · C at the
    # alarm are tested too, until one reads (a) or (b) (rmae.verifier.verification_order)
    backup_ratio: float = 1.0
    # an alarm that persists on muscles just found working (c) moves on to the most anomalous
    # other intact muscle only if its d_j is over escalate_frac · C: one far under C has no
    # anomaly of its own to explain, and a pull on it can read a false (b) (docs/system.md); a
    # broken muscle far under C is the guard's, whose tension collapsed
    escalate_frac: float = 0.5
    # Beyond the paper: a muscle that already carries this much at the pull's start [N] has its
    # wire on, whatever the pull shows: at the gateway's tension clip (a controller commanding
    # every wire in as far as it may) the pull cannot raise it, and "no rise" read as (a). Its
    # verdict is (b) or (c) by Δl_thre. ``from_control``: half the robot's tension_max; inf
    # (never) as the paper.
    loaded_n: float = float("inf")
    w8: float = 1.0
    w9: float = 1.0
    w10: float = 1.0
    search: ZSearchParams = ZSEARCH_DEFAULT

    def __post_init__(self) -> None:
        for name in ("settle_frames", "wind_in_frames"):
            if getattr(self, name) < 0:
                raise RmaeInputError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.wind_in_window < 2:
            raise RmaeInputError(f"wind_in_window must be >= 2, got {self.wind_in_window}")
        if not (np.isfinite(self.wind_in_still_mm) and self.wind_in_still_mm > 0):
            raise RmaeInputError(f"wind_in_still_mm must be > 0, got {self.wind_in_still_mm}")
        if not 0.0 <= self.escalate_frac <= 1.0:
            raise RmaeInputError(f"escalate_frac must be in [0, 1], got {self.escalate_frac}")

    @property
    def max_test_frames(self) -> int:
        """The most frames one pull test can take: the wind-in wait, the pull, two spare."""
        return self.wind_in_frames + self.wind_in_window + self.settle_frames + 2

    @classmethod
    def from_control(cls, control: object, **overrides: object) -> VerifyParams:
        """Thresholds from a schemas.robot.ControlSpec (duck-typed: rmae does not import it)."""
        base = dict(
            dl_pull_mm=float(control.dl_verify_pull_mm),  # type: ignore[attr-defined]
            df_thre_n=float(control.df_verify_thre_n),  # type: ignore[attr-defined]
            dl_thre_mm=float(control.dl_verify_thre_mm),  # type: ignore[attr-defined]
            dl_max_mm=float(control.dl_verify_max_mm),  # type: ignore[attr-defined]
            loaded_n=0.5 * float(control.tension_max_n),  # type: ignore[attr-defined]
        )
        base.update(overrides)  # type: ignore[arg-type]
        return cls(**base)  # type: ignore[arg-type]
