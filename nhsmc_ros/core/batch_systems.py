"""The systems of core/systems.py for a batch of N robots of one kind whose parameters differ:
the same functions of (q, q'), vectors as rows over the batch (q of shape (n, N): each
coordinate one contiguous row, so an operation is one pass over N values) and matrices with a
leading batch axis (N, a, b).

Each function follows the operations of its scalar twin in the same order (a test checks the
agreement), so a batched run equals the scalar one to round-off.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from .systems import (Array, DifferentialDriveRobot, LookaheadPoint, NonholonomicSystem,
                      WheeledMobileRobot)


class BatchSystem:
    """N systems of one class: parameters as (N,) arrays named as the dataclass fields."""

    n = p = r = 0

    def __init__(self, systems: Sequence[NonholonomicSystem]) -> None:
        self.runs = len(systems)
        first = systems[0]
        for f in dataclasses.fields(first):  # type: ignore[arg-type]
            setattr(self, f.name, np.array([getattr(s, f.name) for s in systems], float))

    def M(self, q: Array) -> Array:
        raise NotImplementedError

    def C(self, q: Array, qd: Array) -> Array:
        raise NotImplementedError

    def E(self, q: Array) -> Array:
        raise NotImplementedError

    def A(self, q: Array) -> Array:
        raise NotImplementedError

    def R(self, q: Array) -> Array:
        raise NotImplementedError

    def R_dot(self, q: Array, qd: Array) -> Array:
        raise NotImplementedError

    def S(self, q: Array) -> Array:
        return self.R(q)

    def S_dot(self, q: Array, qd: Array) -> Array:
        """A central difference along q', as NonholonomicSystem.S_dot."""
        h = 1e-6
        return (self.S(q + h * qd) - self.S(q - h * qd)) / (2.0 * h)

    def z(self, q: Array) -> Array:
        raise NotImplementedError

    def z_dot(self, q: Array, qd: Array) -> Array:
        raise NotImplementedError

    def yaw(self, q: Array) -> Array:
        """The planar pose's yaw (REP-103)."""
        return q[2]

    def body_twist(self, q: Array, qd: Array) -> tuple[Array, Array]:
        raise NotImplementedError

    def twist_map(self) -> Array:
        raise NotImplementedError

    def solve_input(self, q: Array, u: Array) -> Array:
        """tau with Ebar tau = u (Ebar = R^T E square for the built-in systems)."""
        ebar = np.matmul(self.R(q).transpose(0, 2, 1), self.E(q))
        return np.linalg.solve(ebar, u.T[:, :, None])[:, :, 0].T

    def Mbar(self, q: Array) -> Array:
        R = self.R(q)
        return np.matmul(np.matmul(R.transpose(0, 2, 1), self.M(q)), R)

    def Cbar(self, q: Array, qd: Array) -> Array:
        R = self.R(q)
        return np.matmul(R.transpose(0, 2, 1), np.matmul(self.M(q), self.R_dot(q, qd))
                         + np.matmul(self.C(q, qd), R))

    def G(self, q: Array) -> Array:
        return np.zeros((self.n, self.runs))


class BatchWmr(BatchSystem):
    """WheeledMobileRobot: z = [y, theta]."""

    n, p, r = 3, 2, 2
    mass: Array
    inertia: Array
    half_axle: Array
    wheel_radius: Array

    def __init__(self, systems: Sequence[NonholonomicSystem]) -> None:
        super().__init__(systems)
        self._half_p = 0.5 * self.wheel_radius  # the factors of solve_input, as the kernel's
        self._half_p_over_l = 0.5 * self.wheel_radius / self.half_axle

    def M(self, q: Array) -> Array:
        out = np.zeros((self.runs, 3, 3))
        out[:, 0, 0] = out[:, 1, 1] = self.mass
        out[:, 2, 2] = self.inertia
        return out

    def C(self, q: Array, qd: Array) -> Array:
        return np.zeros((self.runs, 3, 3))

    def E(self, q: Array) -> Array:
        s, c = np.sin(q[2]), np.cos(q[2])
        P, L = self.wheel_radius, self.half_axle
        out = np.empty((self.runs, 3, 2))
        out[:, 0, 0] = out[:, 0, 1] = -s / P
        out[:, 1, 0] = out[:, 1, 1] = c / P
        out[:, 2, 0] = L / P
        out[:, 2, 1] = -L / P
        return out

    def A(self, q: Array) -> Array:
        out = np.zeros((self.runs, 1, 3))
        out[:, 0, 0], out[:, 0, 1] = np.cos(q[2]), np.sin(q[2])
        return out

    def R(self, q: Array) -> Array:
        out = np.zeros((self.runs, 3, 2))
        out[:, 0, 0] = -np.tan(q[2])
        out[:, 1, 0] = out[:, 2, 1] = 1.0
        return out

    def R_dot(self, q: Array, qd: Array) -> Array:
        c = np.cos(q[2])
        out = np.zeros((self.runs, 3, 2))
        out[:, 0, 0] = -qd[2] / (c * c)
        return out

    def S(self, q: Array) -> Array:
        out = np.zeros((self.runs, 3, 2))
        out[:, 0, 0], out[:, 1, 0] = -np.sin(q[2]), np.cos(q[2])
        out[:, 2, 1] = 1.0
        return out

    def S_dot(self, q: Array, qd: Array) -> Array:
        w = qd[2]
        out = np.zeros((self.runs, 3, 2))
        out[:, 0, 0], out[:, 1, 0] = -np.cos(q[2]) * w, -np.sin(q[2]) * w
        return out

    def z(self, q: Array) -> Array:
        return q[1:3]

    def z_dot(self, q: Array, qd: Array) -> Array:
        return qd[1:3]

    def solve_input(self, q: Array, u: Array) -> Array:
        a = self._half_p * np.cos(q[2]) * u[0]
        b = self._half_p_over_l * u[1]
        return np.stack([a + b, a - b])

    def yaw(self, q: Array) -> Array:
        return q[2] + 0.5 * math.pi

    def body_twist(self, q: Array, qd: Array) -> tuple[Array, Array]:
        return -np.sin(q[2]) * qd[0] + np.cos(q[2]) * qd[1], qd[2]

    def twist_map(self) -> Array:
        return np.broadcast_to(np.eye(2), (self.runs, 2, 2))


class BatchDiffDrive(BatchSystem):
    """DifferentialDriveRobot: z = [phi_r, phi_l], Ebar = I."""

    n, p, r = 5, 2, 2
    mass: Array
    inertia: Array
    wheel_mass: Array
    wheel_inertia: Array
    wheel_inertia_diameter: Array
    half_axle: Array
    wheel_radius: Array
    com_offset: Array

    def M(self, q: Array) -> Array:
        s, c = np.sin(q[2]), np.cos(q[2])
        md = self.mass * self.com_offset
        mt = self.mass + 2.0 * self.wheel_mass
        b, d = self.half_axle, self.com_offset
        it = (self.inertia + self.mass * d * d + 2.0 * self.wheel_mass * b * b
              + 2.0 * self.wheel_inertia_diameter)
        out = np.zeros((self.runs, 5, 5))
        out[:, 0, 0] = out[:, 1, 1] = mt
        out[:, 0, 2] = out[:, 2, 0] = -md * s
        out[:, 1, 2] = out[:, 2, 1] = md * c
        out[:, 2, 2] = it
        out[:, 3, 3] = out[:, 4, 4] = self.wheel_inertia
        return out

    def C(self, q: Array, qd: Array) -> Array:
        md_w = self.mass * self.com_offset * qd[2]
        out = np.zeros((self.runs, 5, 5))
        out[:, 0, 2] = -md_w * np.cos(q[2])
        out[:, 1, 2] = -md_w * np.sin(q[2])
        return out

    def E(self, q: Array) -> Array:
        out = np.zeros((self.runs, 5, 2))
        out[:, 3, 0] = out[:, 4, 1] = 1.0
        return out

    def A(self, q: Array) -> Array:
        s, c = np.sin(q[2]), np.cos(q[2])
        b, r = self.half_axle, self.wheel_radius
        out = np.zeros((self.runs, 3, 5))
        out[:, 0, 0], out[:, 0, 1] = -s, c
        out[:, 1, 0] = out[:, 2, 0] = c
        out[:, 1, 1] = out[:, 2, 1] = s
        out[:, 1, 2], out[:, 2, 2] = b, -b
        out[:, 1, 3] = out[:, 2, 4] = -r
        return out

    def R(self, q: Array) -> Array:
        s, c = np.sin(q[2]), np.cos(q[2])
        h = 0.5 * self.wheel_radius
        k = h / self.half_axle
        out = np.zeros((self.runs, 5, 2))
        out[:, 0, 0] = out[:, 0, 1] = h * c
        out[:, 1, 0] = out[:, 1, 1] = h * s
        out[:, 2, 0], out[:, 2, 1] = k, -k
        out[:, 3, 0] = out[:, 4, 1] = 1.0
        return out

    def R_dot(self, q: Array, qd: Array) -> Array:
        s, c, w = np.sin(q[2]), np.cos(q[2]), qd[2]
        h = 0.5 * self.wheel_radius
        out = np.zeros((self.runs, 5, 2))
        out[:, 0, 0] = out[:, 0, 1] = -h * s * w
        out[:, 1, 0] = out[:, 1, 1] = h * c * w
        return out

    def z(self, q: Array) -> Array:
        return q[3:5]

    def z_dot(self, q: Array, qd: Array) -> Array:
        return qd[3:5]

    def solve_input(self, q: Array, u: Array) -> Array:
        return u.copy()

    def body_twist(self, q: Array, qd: Array) -> tuple[Array, Array]:
        c, s = np.cos(q[2]), np.sin(q[2])
        return c * qd[0] + s * qd[1], qd[2]

    def twist_map(self) -> Array:
        h = 0.5 * self.wheel_radius
        out = np.empty((self.runs, 2, 2))
        out[:, 0, 0] = out[:, 0, 1] = h
        out[:, 1, 0], out[:, 1, 1] = h / self.half_axle, -h / self.half_axle
        return out


class BatchLookahead(BatchSystem):
    """LookaheadPoint on a batched base: z = the point b ahead, R = S W^-1 J^-1."""

    def __init__(self, systems: Sequence[LookaheadPoint]) -> None:
        self.runs = len(systems)
        self.base = batch_system([s.base for s in systems])
        self.n, self.p, self.r = self.base.n, 2, self.base.r
        self.b = np.array([s.b for s in systems], float)
        self._w_inv = np.linalg.inv(self.base.twist_map())

    def M(self, q: Array) -> Array:
        return self.base.M(q)

    def C(self, q: Array, qd: Array) -> Array:
        return self.base.C(q, qd)

    def E(self, q: Array) -> Array:
        return self.base.E(q)

    def A(self, q: Array) -> Array:
        return self.base.A(q)

    def S(self, q: Array) -> Array:
        return self.base.S(q)

    def S_dot(self, q: Array, qd: Array) -> Array:
        return self.base.S_dot(q, qd)

    def yaw(self, q: Array) -> Array:
        return self.base.yaw(q)

    def body_twist(self, q: Array, qd: Array) -> tuple[Array, Array]:
        return self.base.body_twist(q, qd)

    def _j_inv(self, yaw: Array) -> Array:
        c, s, b = np.cos(yaw), np.sin(yaw), self.b
        out = np.empty((self.runs, 2, 2))
        out[:, 0, 0], out[:, 0, 1] = c, s
        out[:, 1, 0], out[:, 1, 1] = -s / b, c / b
        return out

    def R(self, q: Array) -> Array:
        return np.matmul(np.matmul(self.base.S(q), self._w_inv), self._j_inv(self.yaw(q)))

    def R_dot(self, q: Array, qd: Array) -> Array:
        yaw = self.yaw(q)
        c, s, b = np.cos(yaw), np.sin(yaw), self.b
        omega = self.base.body_twist(q, qd)[1]
        j_inv_dot = np.empty((self.runs, 2, 2))
        j_inv_dot[:, 0, 0], j_inv_dot[:, 0, 1] = omega * -s, omega * c
        j_inv_dot[:, 1, 0], j_inv_dot[:, 1, 1] = omega * (-c / b), omega * (-s / b)
        return (np.matmul(np.matmul(self.base.S_dot(q, qd), self._w_inv), self._j_inv(yaw))
                + np.matmul(np.matmul(self.base.S(q), self._w_inv), j_inv_dot))

    def z(self, q: Array) -> Array:
        yaw = self.yaw(q)
        return np.stack([q[0] + self.b * np.cos(yaw), q[1] + self.b * np.sin(yaw)])

    def z_dot(self, q: Array, qd: Array) -> Array:
        yaw = self.yaw(q)
        v, omega = self.base.body_twist(q, qd)
        c, s, b = np.cos(yaw), np.sin(yaw), self.b
        return np.stack([v * c - b * omega * s, v * s + b * omega * c])


BATCHED: dict[type, type[BatchSystem]] = {
    WheeledMobileRobot: BatchWmr,
    DifferentialDriveRobot: BatchDiffDrive,
}


class OneSystem(BatchSystem):
    """One system without a batched form (a user's own class) as a batch of N = 1: its own
    methods on the column q[:, 0]."""

    def __init__(self, system: NonholonomicSystem) -> None:
        self.system, self.runs = system, 1
        self.n, self.p, self.r = system.n, system.p, system.r

    def M(self, q: Array) -> Array:
        return self.system.M(q[:, 0])[None]

    def C(self, q: Array, qd: Array) -> Array:
        return self.system.C(q[:, 0], qd[:, 0])[None]

    def G(self, q: Array) -> Array:
        return np.asarray(self.system.G(q[:, 0]), float)[:, None]

    def E(self, q: Array) -> Array:
        return self.system.E(q[:, 0])[None]

    def A(self, q: Array) -> Array:
        return self.system.A(q[:, 0])[None]

    def R(self, q: Array) -> Array:
        return self.system.R(q[:, 0])[None]

    def R_dot(self, q: Array, qd: Array) -> Array:
        return self.system.R_dot(q[:, 0], qd[:, 0])[None]

    def S(self, q: Array) -> Array:
        return self.system.S(q[:, 0])[None]

    def Mbar(self, q: Array) -> Array:
        return self.system.Mbar(q[:, 0])[None]

    def Cbar(self, q: Array, qd: Array) -> Array:
        return self.system.Cbar(q[:, 0], qd[:, 0])[None]

    def z(self, q: Array) -> Array:
        return np.asarray(self.system.z(q[:, 0]), float)[:, None]

    def z_dot(self, q: Array, qd: Array) -> Array:
        return np.asarray(self.system.z_dot(q[:, 0], qd[:, 0]), float)[:, None]

    def solve_input(self, q: Array, u: Array) -> Array:
        return np.asarray(self.system.solve_input(q[:, 0], u[:, 0]), float)[:, None]


def batch_system(systems: Sequence[NonholonomicSystem]) -> BatchSystem:
    """The batched form of N systems of one kind (all LookaheadPoint or all one class); one
    system without a batched form is `OneSystem`."""
    first = systems[0]
    if not batchable(first):
        if len(systems) != 1:
            raise ValueError(f"{type(first).__name__} has no batched form")
        return OneSystem(first)
    if isinstance(first, LookaheadPoint):
        return BatchLookahead(systems)  # type: ignore[arg-type]
    return BATCHED[type(first)](systems)


def batchable(system: NonholonomicSystem) -> bool:
    base = system.base if isinstance(system, LookaheadPoint) else system
    return type(base) in BATCHED
