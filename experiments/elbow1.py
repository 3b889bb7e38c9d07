"""The paper's 1-DOF experiments on the elbow1 twin, one seed: both tables and the detection part.

Per seed: initial training from the straight-line geometric model; an evaluation before online
learning; the online-learning run (random targets: controller 2 s, rest 0.5 s, random-tension
command 1 s, rest 0.5 s); evaluations after it, intact and with muscle #2 ruptured (no force, its
length reading frozen); online-learning runs with #2 ruptured without and with r, each evaluated.
Evaluation: 5 random targets (the same for every cell of a seed), controller 2 s + rest 0.5 s, no
learning; RMSE_control = |θ_ref − θ| at the end of each rest, RMSE_est = mean |θ_est − θ| over
every frame of the run (estimates computed from that run's f and l). Detection: the detector built
during the intact learning run must stay silent there; then #2 is cut (a) and, separately, its
wire end comes off (b) in the middle of a motion; time to detection, the pull-test verdict and,
for (b), the error of the re-initialised length.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from experiments.protocol import (
    Frame,
    Log,
    Rig,
    evaluation_run,
    online_learning_run,
    random_targets,
)
from rmae import (
    AnomalyDetector,
    Controller,
    ControlParams,
    DetectParams,
    EstimateParams,
    Estimator,
    InitParams,
    OnlineLearner,
    OnlineParams,
    RmaeModel,
    VerifyParams,
    estimate_a,
    estimate_a_prime,
    estimate_plain,
    reinit_length,
    run_pull_test,
    train_initial,
    verification_order,
)
from robot.geometry import GeometricModel
from schemas.robot import RobotSpec
from schemas.robots import load_robot
from sim_plant.calibration import calibrate
from sim_plant.plant import NoiseSpec, SimPlant

CELLS = (
    "no_rupture_before_ol",
    "no_rupture_after_ol",
    "rupture_before_ol",
    "rupture_after_ol_without_r",
    "rupture_after_ol_with_r",
)


@dataclass(frozen=True)
class Config:
    ol_duration_s: float = 240.0
    n_targets: int = 5
    eval_move_s: float = 2.0  # each evaluation target is sent over this long (then 0.5 s rest)
    rupture_number: int = 2
    init: InitParams = field(default_factory=InitParams)
    noise: NoiseSpec = field(
        default_factory=lambda: NoiseSpec(theta_rad=0.001, tension_n=0.3, length_mm=0.05)
    )
    f_rand_max_n: float = 100.0
    # the geometric model's samples include slack wires (f = 0), which a ruptured muscle reads
    f_train_range_n: tuple[float, float] = (0.0, 200.0)
    online: OnlineParams = field(default_factory=OnlineParams)
    # the extra row of every online update (OnlineParams.anchor): elbow1's encoders read 0 near
    # θ = 1.2 rad, not at θ = 0, so the paper's (0, 0, 0) row ("zero") is not a state of this
    # robot; "none" leaves it out, "calibration" puts the robot's own calibration state there
    anchor: str = "calibration"
    detect: DetectParams = field(default_factory=DetectParams)
    control: ControlParams = field(default_factory=ControlParams)
    # A' from method A's substitution (the estimator service's default): from the raw reading
    # of the cut muscle the search ends in another basin on whole stretches of motion
    estimate: EstimateParams = field(
        default_factory=lambda: EstimateParams(a_prime_start="substituted")
    )
    # the ruptured #2's reading: None holds it at its value at the rupture; the paper's 1-DOF
    # run held it at a constant 100 mm
    rupture_hold_mm: float | None = None
    # True: no held reading; the slack wire's motor winds under f_bias to the over-wind stop
    # (l_ref − Δl_verify_max), so the reading follows the command, as the plant does by itself,
    # in the running system and on the paper's real arm (its #9: "shortens until Δl_max")
    rupture_wind: bool = False
    detect_offset_mm: float = 57.0  # the paper's #8 end point came off and shortened 57 mm
    # learning without r is learning by a system that never verified the rupture, so it never
    # deleted its samples: that run starts with the intact run's store. False starts it empty
    without_r_keeps_store: bool = True
    # the low-level control's bias tension [N]; None keeps elbow1's 15 N. Stiffness control holds
    # no wire under it, so the paper's w1‖f‖ plans an infeasible slack antagonist where gravity
    # helps (elbow1's extended end); the encoders are re-zeroed under the new bias
    f_bias_n: float | None = None
    is_quick: bool = False  # made by Config.quick(): shorter runs (the report says so)

    @classmethod
    def quick(cls) -> Config:
        return cls(
            is_quick=True,
            ol_duration_s=60.0,
            n_targets=3,
            init=InitParams(n_samples=20000, epochs=50),
            # the short learning run must still fill the anomaly model (experiments/README.md)
            detect=DetectParams(min_samples=20),
        )


class Elbow1:
    """One seed of the experiment; ``run()`` returns its metrics."""

    robot = "elbow1"  # the robot description the twin and the geometric model are built from

    def __init__(self, seed: int, cfg: Config) -> None:
        if cfg.rupture_wind and cfg.rupture_hold_mm is not None:
            raise ValueError("rupture_wind and rupture_hold_mm exclude each other")
        self.seed, self.cfg = seed, cfg
        self.spec = load_robot(self.robot)
        if cfg.f_bias_n is not None:
            self.spec = with_bias_tension(self.spec, cfg.f_bias_n)
        self.geo = GeometricModel(self.spec)
        self.plant = self.make_plant(seed)
        self.rig = Rig(self.plant, self.geo)
        self.i = self.spec.muscle_index(cfg.rupture_number)
        self.r = np.ones(self.spec.M)
        self.r[self.i] = 0.0
        self.targets = random_targets(self.rig, cfg.n_targets, np.random.default_rng(seed + 1000))
        self.online = online_params(cfg, self.plant)
        self.out: dict[str, Any] = {"estimator": {}, "controller": {}, "curves": {}}
        self.out["a_prime_start"] = cfg.estimate.a_prime_start
        self.out["tension_floor"] = cfg.control.tension_floor
        self.out["tension_bound"] = cfg.control.tension_bound
        self.out["rupture_hold_mm"] = cfg.rupture_hold_mm
        self.out["rupture_wind"] = cfg.rupture_wind
        self.out["f_bias_n"] = self.spec.control.f_bias_n
        self.out["online_lr"] = self.online.lr
        self.out["targets_rad"] = self.targets.tolist()
        self.out["anchor"] = {
            "kind": self.online.anchor_kind,
            "theta_rad": list(self.online.anchor_theta_rad),
            "l_mm": list(self.online.anchor_l_mm),
        }

    # ----------------------------------------------------------------- pieces
    def make_plant(self, seed: int) -> SimPlant:
        """The twin the experiment runs on (a subclass adds its hidden effects)."""
        return SimPlant(self.spec, noise=self.cfg.noise, seed=seed)

    def _reset(self, rupture: bool) -> None:
        self.plant.reset()
        if rupture and self.cfg.rupture_wind:
            self.plant.rupture(self.cfg.rupture_number, "a")
        elif rupture:
            hold = self.cfg.rupture_hold_mm
            if hold is None:
                hold = float(self.plant.read().length_mm[self.i])
            self.plant.rupture(self.cfg.rupture_number, "a", hold_length_mm=hold)
        self.rig.reading = self.plant.read()

    def _controller(self, model: RmaeModel, with_r: bool) -> Controller:
        r = self.r if with_r else None
        return Controller.from_spec(model, self.spec, params=self.cfg.control, r=r)

    def evaluate(self, cell: str, model: RmaeModel, rupture: bool) -> None:
        """Fill one column of both tables."""
        ctl_methods = ("without_r", "with_r") if rupture else ("without_r",)
        self.out["controller"][cell] = {}
        for method in ctl_methods:
            self._reset(rupture)
            log = Log()
            self.rig.observers = [log]
            ctl = self._controller(model, method == "with_r")
            errs = evaluation_run(self.rig, ctl, self.targets, move_s=self.cfg.eval_move_s)
            self.out["controller"][cell][method] = float(errs.mean())
            self.out["controller"][cell][method + "_per_target"] = errs.tolist()
            if method == "without_r":
                self.out["estimator"][cell] = self._estimates(cell, model, log, rupture)

    def _estimates(self, cell: str, model: RmaeModel, log: Log, rupture: bool) -> dict[str, float]:
        f, l, th = log.array("f_n"), log.array("l_mm"), log.array("theta_true_rad")

        def err(est: np.ndarray) -> float:
            return float(np.mean(np.linalg.norm(est - th, axis=1)))

        def sequential(method: str) -> np.ndarray:
            est = Estimator(model, method, r=self.r, params=self.cfg.estimate)  # type: ignore[arg-type]
            return np.array([est.estimate(f[k], l[k]) for k in range(len(f))])

        res = {"plain": err(estimate_plain(model, f, l))}
        self.out.setdefault("l_share", {})[cell] = l_share(model, self.geo, f, l, th, self.i)
        if rupture:
            res["A"] = err(sequential("A"))
            self.out.setdefault("a_gain", {})[cell] = a_gain(model, f, l, th, self.r)
            if self.cfg.estimate.a_prime_start == "substituted":  # needs the previous estimate
                res["A_prime"] = err(sequential("A_prime"))
            else:
                res["A_prime"] = err(estimate_a_prime(model, f, l, self.r, self.cfg.estimate))
        return res

    def learn(
        self,
        model: RmaeModel,
        rupture: bool,
        with_r: bool,
        tag: str,
        detector: AnomalyDetector | None = None,
        store: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> RmaeModel:
        """One online-learning run on a copy of ``model``, its learner starting with ``store``
        (θ, f, l rows) when given; returns the learned copy (``self.store``: its samples)."""
        learned = model.copy()
        self._reset(rupture)
        learner = OnlineLearner(learned, self.online, r=self.r if with_r else None, seed=self.seed)
        carried = 0 if store is None else learner.extend_store(*store)
        ctl = self._controller(learned, with_r)
        times: list[float] = []
        errs: list[float] = []
        alarms: list[float] = []

        def observe(fr: Frame) -> None:
            res = learner.observe(fr.theta_rad, fr.f_n, fr.l_mm)
            if detector is not None:
                if res.taken:
                    detector.add_sample(fr.f_n, fr.l_mm)
                if detector.check(fr.f_n, fr.l_mm).any:
                    alarms.append(fr.t_s)
            if round(fr.t_s * 100) % 10 == 0:  # the learning curve, every 0.1 s
                est = estimate_plain(learned, fr.f_n, fr.l_mm)
                times.append(fr.t_s)
                errs.append(float(np.linalg.norm(est - fr.theta_true_rad)))

        self.rig.observers = [observe]
        rng = np.random.default_rng([self.seed, zlib.crc32(tag.encode())])  # stable per run
        online_learning_run(
            self.rig,
            ctl,
            learner,
            self.cfg.ol_duration_s,
            rng,
            (self.spec.control.f_bias_n, self.cfg.f_rand_max_n),
        )
        self.out["curves"][tag] = {
            "t_s": times,
            "rmse_est": errs,
            "n_samples": learner.n_samples,
            "carried_samples": carried,
            "updates": learned.version,
        }
        self.store = learner.samples()
        if detector is not None:
            self.out.setdefault("detection", {})["alarms_during_learning"] = len(alarms)
            self.out["detection"]["alarm_times_s"] = alarms[:20]
            self.out["detection"]["detector_samples"] = detector.n_samples
        return learned

    # ----------------------------------------------------------------- detection
    def detect_and_verify(
        self,
        model: RmaeModel,
        det: AnomalyDetector,
        kind: str,
        number: int | None = None,
        postures: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> dict[str, Any]:
        """A motion (``postures``: from, to; default the first two targets) with muscle
        ``number`` (default the rupture muscle) breaking half way; detection, pull test, (b)
        re-initialisation."""
        number = self.cfg.rupture_number if number is None else number
        self._reset(False)
        ctl = self._controller(model, False)
        vp = VerifyParams.from_control(self.spec.control)
        t_rupture, t_detect, hit_at = None, None, None
        cleared: set[int] = set()  # muscles found working (c): an alarm on them alone moves on
        alarm: tuple[list[int], list[int]] | None = None  # (flagged, verification order)

        def watch(fr: Frame) -> None:
            nonlocal t_detect, alarm, hit_at
            if t_rupture is None or alarm is not None:
                return
            hit = det.check(fr.f_n, fr.l_mm)
            if not hit.any:
                return
            flagged = np.flatnonzero(hit.flagged).tolist()
            # the verifier service's rule: the flagged muscle, then the others over C; muscles
            # just found working give way to the most anomalous other one
            todo, backups = verification_order(hit.d, flagged, det.r, det.params.c_thre, cleared)
            order = todo + backups
            alarm = (flagged, order)
            hit_at = fr.t_s
            if t_detect is None:
                t_detect = fr.t_s

        self.rig.observers = [watch]
        if postures is None:
            postures = (self.targets[0], self.targets[1 % len(self.targets)])
        theta0, theta1 = postures
        self.rig.control_to(ctl, theta0, 2.0)
        self.rig.rest(0.5)
        tau = self.geo.tau_ref_nm(theta1[None])[0]
        goal = ctl.solve(theta1, self.rig.reading.tension_n, tau).l_ref_mm
        start = self.plant.l_ref_mm
        n = 200
        for k in range(1, n + 1):  # the second motion; the muscle breaks at its middle
            if k == n // 2:
                if kind == "b":
                    self.plant.rupture(number, "b", offset_mm=self.cfg.detect_offset_mm)
                else:
                    self.plant.rupture(number, kind)  # type: ignore[arg-type]
                t_rupture = self.plant.time_s
            self.plant.set_length_command(start + (goal - start) * (k / n))
            self.rig.frame("control")
        res: dict[str, Any] = {"t_rupture_s": t_rupture, "verdicts": {}, "rounds": []}
        for _round in range(self.spec.M):  # each round: wait for an alarm, verify its muscles
            for _ in range(300):  # keep holding while the detector looks
                if alarm is not None:
                    break
                self.rig.frame("hold")
            if alarm is None:
                break
            flagged, order = alarm
            res["rounds"].append(
                {
                    "t_s": hit_at,
                    "flagged": [self.spec.muscles[j].number for j in flagged],
                    "verified": [self.spec.muscles[j].number for j in order],
                }
            )
            broken = self._verify(model, order, vp, res)
            if broken:
                break
            cleared.update(order)
            self.rig.observers = [watch]
            alarm = None
        first = res["rounds"][0] if res["rounds"] else {"flagged": [], "verified": []}
        res["detected"] = t_detect is not None
        res["flagged_muscles"] = first["flagged"]
        res["over_threshold"] = first["verified"]
        if t_detect is not None and t_rupture is not None:
            res["time_to_detect_s"] = t_detect - t_rupture
        return res

    def _verify(
        self, model: RmaeModel, order: list[int], vp: VerifyParams, res: dict[str, Any]
    ) -> bool:
        """Pull tests in ``order`` until one muscle reads (a) or (b); True if one did."""
        for j in order:
            verdict = self._pull(j, vp)
            res["verdicts"][str(self.spec.muscles[j].number)] = verdict
            if verdict == "b":
                rd = self.plant.read()
                l_est = reinit_length(model, j, rd.theta_rad, rd.tension_n, rd.length_mm)
                true_mm = float(self.plant.true_muscle_lengths()[j])
                res["reinit_error_mm"] = float(l_est[j] - true_mm)
                res["reading_error_before_mm"] = float(rd.length_mm[j] - true_mm)
            if verdict in ("a", "b"):
                return True  # found the broken one; the others are left alone
        return False

    def _pull(self, j: int, vp: VerifyParams) -> str:
        before = float(self.plant.l_ref_mm[j])
        self.rig.observers = []
        verdict, _ = run_pull_test(self.rig, j, before, vp)
        if verdict.value == "c":  # a working muscle gets its command back
            self.rig.send_length(j, before)
        return str(verdict.value)

    # ----------------------------------------------------------------- the whole seed
    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
        """Initial training samples: the straight-line geometric model's."""
        return self.geo.sample(n, rng, tension_range_n=self.cfg.f_train_range_n)

    def initial_model(self) -> RmaeModel:
        """RMAE's initial training from ``sample``."""
        model0: RmaeModel
        model0, report = train_initial(
            self.robot,
            self.spec.D,
            self.spec.M,
            self.sample,
            self.cfg.init,
            seed=self.seed,
            show_bar=False,
        )
        self.out["initial_training"] = {"errors": report.errors, "best_epoch": report.best_epoch}
        return model0

    def tables(self, model0: RmaeModel) -> tuple[RmaeModel, AnomalyDetector]:
        """Every cell of both tables from the initial model; returns the intact learned model
        and the detector built during its learning run."""
        self.evaluate("no_rupture_before_ol", model0, rupture=False)
        det = AnomalyDetector(model0, self.cfg.detect)
        model1 = self.learn(model0, rupture=False, with_r=False, tag="ol_intact", detector=det)
        det.set_model(model1)
        self.evaluate("no_rupture_after_ol", model1, rupture=False)
        self.evaluate("rupture_before_ol", model1, rupture=True)
        intact_store = self.store if self.cfg.without_r_keeps_store else None
        model_wo = self.learn(
            model1, rupture=True, with_r=False, tag="ol_rupture_without_r", store=intact_store
        )
        self.evaluate("rupture_after_ol_without_r", model_wo, rupture=True)
        model_w = self.learn(model1, rupture=True, with_r=True, tag="ol_rupture_with_r")
        self.evaluate("rupture_after_ol_with_r", model_w, rupture=True)
        return model1, det

    def run(self) -> dict[str, Any]:
        model1, det = self.tables(self.initial_model())
        det.resume()
        self.out["detection"]["a"] = self.detect_and_verify(model1, det, "a")
        self.out["detection"]["b"] = self.detect_and_verify(model1, det, "b")
        self.out["seed"] = self.seed
        return self.out


def a_gain(
    model: RmaeModel,
    f_n: np.ndarray,
    l_mm: np.ndarray,
    theta_rad: np.ndarray,
    r: np.ndarray,
    every: int = 25,
    step_rad: float = 0.05,
) -> float:
    """Method A's dependence on its own previous estimate, ∂θ_est/∂θ_prev (mean over joints),
    by central differences at θ_prev = θ ± step on every ``every``-th frame; the median.

    Near 0 the estimate comes from the intact muscles' readings; near 1 it mostly repeats the
    previous one, and the intact muscles' errors reach the fixed point 1/(1 − gain) times larger.
    """
    k = np.arange(0, len(f_n), every)
    f, l, th = f_n[k], l_mm[k], theta_rad[k]
    up = estimate_a(model, f, l, r, th + step_rad)
    down = estimate_a(model, f, l, r, th - step_rad)
    return float(np.median(np.mean((up - down) / (2.0 * step_rad), axis=1)))


def l_share(
    model: RmaeModel,
    geo: GeometricModel,
    f_n: np.ndarray,
    l_mm: np.ndarray,
    theta_rad: np.ndarray,
    i: int,
    every: int = 25,
    step_mm: float = 0.5,
) -> float:
    """How much of the plain estimate muscle ``i``'s length reading carries: ∂θ_est/∂l_i times
    the twin's ∂l_i/∂θ (the geometric model's, exact for a straight route), trace over joints /
    D, by central differences on every ``every``-th frame; the median.

    Summed over every muscle it is about 1 for an estimator that follows θ. Near 0 the network
    ignores l_i, so a frozen reading of it costs nothing; at s a frozen l_i holds each estimate
    s times the distance moved since the rupture back, and method A's ∂θ_est/∂θ_prev, which
    feeds l_i from its previous estimate, is about s as well.
    """
    k = np.arange(0, len(f_n), every)
    f, l, th = f_n[k], l_mm[k], theta_rad[k]
    up, down = l.copy(), l.copy()
    up[:, i] += step_mm
    down[:, i] -= step_mm
    d = (estimate_plain(model, f, up) - estimate_plain(model, f, down)) / (2.0 * step_mm)
    g = geo.jacobian(th)[:, i, :]  # (n, D) mm/rad
    return float(np.median(np.einsum("nd,nd->n", d, g) / th.shape[1]))


def with_bias_tension(spec: RobotSpec, f_bias_n: float) -> RobotSpec:
    """``spec`` with the stiffness control's bias tension ``f_bias_n`` [N], its encoders zeroed
    at the nominal posture under that bias as the description's own are under its f_bias
    (sim_plant.calibration), so its calibration state stays the robot's."""
    if not (np.isfinite(f_bias_n) and 0.0 <= f_bias_n < spec.control.tension_max_n):
        raise ValueError(
            f"f_bias_n must be in [0, {spec.control.tension_max_n:g}) N, got {f_bias_n}"
        )
    data = spec.model_dump()
    data["control"]["f_bias_n"] = float(f_bias_n)
    return calibrate(data)


def calibration_state(plant: SimPlant) -> tuple[np.ndarray, np.ndarray]:
    """The robot's calibration state (θ_cal [rad], l_cal [mm]), its wires slack (f = 0): the
    description's own (``RobotSpec.calibration_state``, which equals the twin's wrapped route
    minus the encoder origin at the nominal posture: tests/sim_plant/test_specs.py)."""
    cal = plant.spec.calibration_state()
    if cal is None:
        raise ValueError(f"{plant.spec.name}: no nominal_theta_rad, so no calibration posture")
    return np.asarray(cal[0], dtype=float), np.asarray(cal[1], dtype=float)


def online_params(cfg: Config, plant: SimPlant) -> OnlineParams:
    """cfg.online with the anchor row cfg.anchor asks for."""
    if cfg.anchor == "calibration":
        theta, l_mm = calibration_state(plant)
        return replace(
            cfg.online,
            anchor="calibration",
            anchor_theta_rad=tuple(theta.tolist()),
            anchor_l_mm=tuple(l_mm.tolist()),
        )
    return replace(cfg.online, anchor=cfg.anchor)
