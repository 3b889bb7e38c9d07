"""The controller's core: the latest model, r and target in; one length command per sensor frame.

As in the paper, the controller solves once per target (z from h_enc,i(θ_ref, f_cur) at the frame
the target takes effect, then the z-update loop) and sends the resulting l_ref over ``move_s``,
interpolating from the command it sent before; then it holds. Re-solving every frame would feed
f_cur back into the solve and make the muscles chatter, so the robot would never be at rest. A new
rupture vector re-solves at once. Targets carry the plant time from which they hold (``t_ns``), so
one published ahead of time takes effect on the same frame however late it travels: lock-step runs
stay reproducible. Without a target the controller holds the robot's nominal posture.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bus.core import ServiceCore
from rmae.controller import Controller
from rmae.model import RmaeModel
from rmae.params import ControlParams
from robot.geometry import GeometricModel
from robot.postures import rest_posture
from schemas.messages import JointTarget, LengthCommand, RuptureState, SensorFrame
from schemas.robot import RobotSpec


@dataclass
class ControllerCore(ServiceCore):
    spec: RobotSpec
    use_rupture: bool = True  # False runs the paper's "controller w/o r"
    params: ControlParams = field(default_factory=ControlParams)
    controller: Controller | None = None
    r: np.ndarray | None = None
    targets: list[tuple[int, int, np.ndarray, np.ndarray | None]] = field(default_factory=list)
    tau_cache: dict[tuple[float, ...], np.ndarray] = field(default_factory=dict)
    move_s: float = 2.0
    seq_out: int = 0
    geo: GeometricModel | None = None  # τ_ref from the geometric model, built on first use
    solved_for: tuple[int, int] | None = None  # (t_ns, seq) of the target the plan is for
    plan: tuple[np.ndarray, np.ndarray, int] | None = None  # l_from, l_to, t_start_ns
    last_cmd_mm: np.ndarray | None = None
    solves: int = 0

    def apply_model(self, model: RmaeModel) -> None:
        if self.controller is None:
            self.controller = Controller.from_spec(model, self.spec, params=self.params)
        else:
            self.controller.set_model(model)
        if self.r is not None:
            self.controller.set_rupture(self.r)

    def apply_rupture(self, old: RuptureState | None, state: RuptureState) -> None:
        r = np.asarray(state.r if self.use_rupture else [1] * self.spec.M, dtype=np.float32)
        changed = self.r is None or not np.array_equal(r, self.r)
        self.r = r
        if self.controller is not None:
            self.controller.set_rupture(self.r)
        if changed:
            self.solved_for = None  # re-solve with the new r on the next frame

    def on_target(self, target: JointTarget) -> None:
        tau = None if target.tau_ref_nm is None else np.asarray(target.tau_ref_nm)
        entry = (target.t_ns, target.seq, np.asarray(target.theta_ref_rad), tau)
        bisect.insort(self.targets, entry, key=lambda e: (e[0], e[1]))
        del self.targets[:-64]  # only the recent past and near future matter

    def target_at(self, t_ns: int) -> tuple[tuple[int, int], np.ndarray, np.ndarray | None]:
        current = None
        for entry in self.targets:
            if entry[0] > t_ns:
                break
            current = entry
        if current is None:
            return (-1, -1), rest_posture(self.spec), None
        return (current[0], current[1]), current[2], current[3]

    def tau_ref(self, theta_ref: np.ndarray, given: np.ndarray | None) -> np.ndarray:
        if given is not None:
            return given
        key = tuple(np.round(theta_ref, 6))
        if key not in self.tau_cache:
            if len(self.tau_cache) > 256:
                self.tau_cache.clear()
            tau = self._geometric().tau_ref_nm(np.asarray(theta_ref, dtype=float)[None, :])
            self.tau_cache[key] = np.asarray(tau, dtype=float)[0]
        return self.tau_cache[key]

    def _geometric(self) -> GeometricModel:
        if self.geo is None:
            self.geo = GeometricModel(self.spec)
        return self.geo

    def detail(self) -> dict[str, Any]:
        return {
            "solves": self.solves,
            "use_rupture": self.use_rupture,
            "tension_bound": self.params.tension_bound,
            **dict(self.ignored),
            "core_model_version": self.model_version,
            "core_rupture_version": self.rupture_version,
        }

    def on_frame(self, frame: SensorFrame) -> LengthCommand | None:
        if self.controller is None:
            self.ignored["no_model"] += 1
            return None
        key, theta_ref, tau_given = self.target_at(frame.t_ns)
        if key != self.solved_for or self.plan is None:
            res = self.controller.solve(
                theta_ref, np.asarray(frame.tension_n), self.tau_ref(theta_ref, tau_given)
            )
            start = self.last_cmd_mm
            if start is None:
                start = np.asarray(frame.length_mm, dtype=float)
            self.plan = (start, np.asarray(res.l_ref_mm, dtype=float), frame.t_ns)
            self.solved_for = key
            self.solves += 1
        l_from, l_to, t0 = self.plan
        a = min(1.0, max(0.0, (frame.t_ns - t0) * 1e-9 / self.move_s)) if self.move_s > 0 else 1.0
        l_ref = l_from + a * (l_to - l_from)
        self.last_cmd_mm = l_ref
        self.seq_out += 1
        return LengthCommand(
            seq=self.seq_out,
            answers_seq=frame.seq,
            t_ns=frame.t_ns,
            l_ref_mm=[float(x) for x in l_ref],
            source="controller",
        )
