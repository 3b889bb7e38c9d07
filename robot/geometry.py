"""The straight-line geometric model of a RobotSpec, in numpy and batched.

Each route is straight lines through its origin, relay and insertion points (wraps ignored), the
kinematics is the hinge chain of the spec, and the elastic law turns tension into stretch. This is
what the real robot's designers know before any learning, so it is deliberately wrong where routes
wrap; the twin (``RouteProbe``) has the true lengths.

Units: theta [rad], f [N], l [mm] (encoder units, l = route - stretch - length_origin_mm),
G = dl/dtheta [mm/rad], tau [N m]. Static equilibrium: tau_ref + G^T f / 1000 = 0.
"""

from __future__ import annotations

import numpy as np

from schemas.robot import RobotSpec


def _rotations(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(3,), (N,) -> (N, 3, 3) rotations about ``axis`` (Rodrigues)."""
    k = axis / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.asarray(np.eye(3) + s * K + (1.0 - c) * (K @ K))


class GeometricModel:
    """Straight-line muscle lengths, muscle Jacobian and gravity torque of ``spec``."""

    def __init__(self, spec: RobotSpec) -> None:
        self.spec = spec
        self._order = self._topological(spec)
        self._origin_mm = np.array([m.length_origin_mm for m in spec.muscles])
        g = np.asarray(spec.gravity_m_per_s2, dtype=float)
        self._gravity = g

    @staticmethod
    def _topological(spec: RobotSpec) -> list[str]:
        done: list[str] = []
        pending = [b.name for b in spec.bodies]
        parent = {b.name: b.parent for b in spec.bodies}
        while pending:
            name = next(n for n in pending if parent[n] == "world" or parent[n] in done)
            pending.remove(name)
            done.append(name)
        return done

    def body_frames(self, theta_rad: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """(N, D) -> {body: (R (N,3,3), p (N,3))} world frames; 'world' included."""
        theta = np.atleast_2d(np.asarray(theta_rad, dtype=float))
        n = theta.shape[0]
        frames = {"world": (np.broadcast_to(np.eye(3), (n, 3, 3)), np.zeros((n, 3)))}
        bodies = {b.name: b for b in self.spec.bodies}
        for name in self._order:
            b = bodies[name]
            R0, p0 = frames[b.parent]
            p = p0 + R0 @ np.asarray(b.pos_m)
            R = R0
            for d, j in enumerate(self.spec.joints):
                if j.body == name:
                    R = R @ _rotations(np.asarray(j.axis, dtype=float), theta[:, d])
            frames[name] = (R, p)
        return frames

    def route_lengths_mm(self, theta_rad: np.ndarray) -> np.ndarray:
        """(N, D) -> (N, M) straight-line route lengths [mm]."""
        frames = self.body_frames(theta_rad)
        out = []
        for m in self.spec.muscles:
            pts = [frames[p.body][1] + frames[p.body][0] @ np.asarray(p.pos_m) for p in m.points]
            seg = [np.linalg.norm(b - a, axis=1) for a, b in zip(pts[:-1], pts[1:], strict=True)]
            out.append(np.sum(seg, axis=0) * 1000.0)
        return np.stack(out, axis=1)

    def stretch_mm(self, tension_n: np.ndarray) -> np.ndarray:
        """(N, M) tensions [N] -> stretch of each elastic element [mm] (0 when slack)."""
        f = np.maximum(np.asarray(tension_n, dtype=float), 0.0)
        k1 = np.array([m.elastic.k1_n_per_m for m in self.spec.muscles])
        k2 = np.array([m.elastic.k2_n_per_m2 for m in self.spec.muscles])
        quad = (-k1 + np.sqrt(k1 * k1 + 4.0 * k2 * f)) / (2.0 * np.where(k2 > 0, k2, 1.0))
        return np.asarray(np.where(k2 > 0, quad, f / k1) * 1000.0)

    def lengths_mm(self, theta_rad: np.ndarray, tension_n: np.ndarray | None = None) -> np.ndarray:
        """(N, D) [, (N, M)] -> (N, M) encoder lengths [mm]; no tension = no stretch."""
        l = self.route_lengths_mm(theta_rad) - self._origin_mm
        return np.asarray(l if tension_n is None else l - self.stretch_mm(tension_n))

    def jacobian(self, theta_rad: np.ndarray, h_rad: float = 1e-6) -> np.ndarray:
        """(N, D) -> (N, M, D) muscle Jacobian G = dl/dtheta [mm/rad] (central differences)."""
        theta = np.atleast_2d(np.asarray(theta_rad, dtype=float))
        n, D = theta.shape
        steps = np.eye(D) * h_rad
        up = self.route_lengths_mm((theta[:, None, :] + steps).reshape(-1, D)).reshape(n, D, -1)
        dn = self.route_lengths_mm((theta[:, None, :] - steps).reshape(-1, D)).reshape(n, D, -1)
        return np.transpose((up - dn) / (2.0 * h_rad), (0, 2, 1))

    def gravity_torque_nm(self, theta_rad: np.ndarray) -> np.ndarray:
        """(N, D) -> (N, D) generalized gravity force on each hinge [N m]."""
        theta = np.atleast_2d(np.asarray(theta_rad, dtype=float))
        frames = self.body_frames(theta)
        bodies = {b.name: b for b in self.spec.bodies}
        out = np.zeros_like(theta)
        for d, j in enumerate(self.spec.joints):
            R_j, p_j = frames[j.body]
            axis = R_j @ (np.asarray(j.axis) / np.linalg.norm(j.axis))
            for name in self._subtree(j.body):
                R, p = frames[name]
                com = p + R @ np.asarray(bodies[name].com_m)
                weight = bodies[name].mass_kg * self._gravity
                out[:, d] += np.einsum("ni,i->n", np.cross(axis, com - p_j), weight)
        return out

    def _subtree(self, root: str) -> list[str]:
        names = [root]
        changed = True
        while changed:
            changed = False
            for b in self.spec.bodies:
                if b.parent in names and b.name not in names:
                    names.append(b.name)
                    changed = True
        return names

    def tau_ref_nm(self, theta_rad: np.ndarray) -> np.ndarray:
        """(N, D) -> (N, D) tau_ref: muscles hold theta when tau_ref + G^T f/1000 = 0."""
        return -self.gravity_torque_nm(theta_rad)

    def sample(
        self,
        n: int,
        rng: np.random.Generator,
        tension_range_n: tuple[float, float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """n samples (theta (n,D) uniform in the joint ranges, f (n,M) uniform, l (n,M))."""
        lo, hi = np.array(self.spec.joint_ranges_rad()).T
        f_lo, f_hi = tension_range_n or (self.spec.control.f_bias_n, 200.0)
        theta = rng.uniform(lo, hi, size=(n, self.spec.D))
        f = rng.uniform(f_lo, f_hi, size=(n, self.spec.M))
        return theta, f, self.lengths_mm(theta, f)
