"""The plant as an independent physics engine: MuJoCo, wheel-floor contact with friction (the
nonholonomic constraints hold only while traction lasts). Same interface as plant.Plant; the
state q, q' of the system is read off MuJoCo's qpos/qvel, and the slip is what the exact plant
cannot have (`slip()`: lateral velocity of the axle midpoint, longitudinal slip of each wheel,
m/s). `mujoco` is imported only when this plant is built.
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from .disturbances import Disturbance
from .errors import ConfigError
from .mjcf import MujocoSettings, geometry, robot_mjcf
from .plant import initial_vectors
from .arrays import Vector
from .systems import Array, NonholonomicSystem

SETTLE_S = 0.3
"""Reset lets the robot settle on its contacts for this long (pose held in the plane)."""
WARNINGS: deque[str] = deque(maxlen=8)
"""MuJoCo's last warnings. Taken over from its default handler, which prints them and writes
MUJOCO_LOG.TXT into the working directory; an unstable run's error quotes them."""


class PlantUnstable(ConfigError):
    """MuJoCo's accelerations went non-finite or huge (it would reset the robot)."""


def import_mujoco() -> Any:
    """The mujoco module, or a ConfigError that says how to install it."""
    try:
        import mujoco
    except ImportError:
        raise ConfigError("plant.engine mujoco needs the mujoco package (about 200 MB): "
                          "pip install mujoco") from None
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(WARNINGS.append)
    return mujoco


class MujocoPlant:
    """The robot in MuJoCo, torque held over each `step` (zero-order hold), as plant.Plant."""

    method = "mujoco"

    def describe(self) -> str:
        """The plant in the log's words."""
        s = self.settings
        contacts = ("its own contacts" if s.model_file and not s.urdf
                    else f"friction {list(s.friction)}")
        return f"MuJoCo ({s.model_file or 'generated model'}, {contacts}, step " \
               f"{s.timestep * 1e3:g} ms)"

    def __init__(self, system: NonholonomicSystem, disturbance: Disturbance | None = None,
                 settings: MujocoSettings | None = None) -> None:
        mj = self._mj = import_mujoco()
        self.system = system
        self.settings = settings = settings or MujocoSettings()
        self.disturbance = disturbance or Disturbance(system.n)
        if self.disturbance.n != system.n:
            raise ConfigError(f"disturbance has {self.disturbance.n} entries, system has "
                              f"{system.n}")
        self.model = self._load(mj, system, settings)
        self.data = mj.MjData(self.model)
        self._bind(mj, system, settings)
        self.reset(np.zeros(system.n), np.zeros(system.n))

    # -- model ------------------------------------------------------------------------------
    @staticmethod
    def _load(mj: Any, system: NonholonomicSystem, s: MujocoSettings) -> Any:
        if not s.model_file:
            return mj.MjModel.from_xml_string(robot_mjcf(system, s))
        path = Path(s.model_file)
        if not path.is_file():
            raise ConfigError(f"plant.model_file {s.model_file!r} is not a file")
        try:
            spec = mj.MjSpec.from_file(str(path))
            if s.urdf:
                _complete_urdf(mj, spec, system, s)
            model = spec.compile()
        except ValueError as exc:
            raise ConfigError(f"plant.model_file {s.model_file!r}: MuJoCo cannot load it: "
                              f"{str(exc).strip()}") from None
        model.opt.timestep = s.timestep
        return model

    def _bind(self, mj: Any, system: NonholonomicSystem, s: MujocoSettings) -> None:
        """Find the base's free joint, the wheel joints and the actuators (ConfigError naming
        what the model lacks)."""
        m = self.model
        names = {kind: [mj.mj_id2name(m, obj, i) for i in range(count)] for kind, obj, count in (
            ("body", mj.mjtObj.mjOBJ_BODY, m.nbody), ("joint", mj.mjtObj.mjOBJ_JOINT, m.njnt),
            ("actuator", mj.mjtObj.mjOBJ_ACTUATOR, m.nu))}
        where = s.model_file or "the generated model"

        def find(kind: str, name: str, param: str) -> int:
            if name not in names[kind]:
                plural = "bodies" if kind == "body" else kind + "s"
                raise ConfigError(f"{where} has no {kind} {name!r} ({param}); its {plural}: "
                                  f"{[n for n in names[kind] if n]}")
            return names[kind].index(name)

        body = find("body", s.base_body, "plant.mujoco.base_body")
        free = [j for j in range(m.njnt) if m.jnt_bodyid[j] == body
                and m.jnt_type[j] == mj.mjtJoint.mjJNT_FREE]
        if not free:
            raise ConfigError(f"{where}: body {s.base_body!r} (plant.mujoco.base_body) has no "
                              "free joint: the robot must move freely on the floor")
        self._body = body
        self._qadr = int(m.jnt_qposadr[free[0]])
        self._vadr = int(m.jnt_dofadr[free[0]])
        actuators = s.actuators or system.actuator_names
        if len(actuators) != system.r:
            raise ConfigError(f"plant.mujoco.actuators needs {system.r} names (one per actuator "
                              f"{list(system.actuator_names)}), got {list(actuators)}")
        self._act = [find("actuator", a, "plant.mujoco.actuators") for a in actuators]
        joints = s.wheel_joints or tuple(f"{a}_joint" for a in system.actuator_names)
        if len(joints) != 2:
            raise ConfigError(f"plant.mujoco.wheel_joints needs 2 hinge joints (right, left), "
                              f"got {list(joints)}")
        ids = [find("joint", j, "plant.mujoco.wheel_joints") for j in joints]
        if any(m.jnt_type[j] != mj.mjtJoint.mjJNT_HINGE for j in ids):
            raise ConfigError(f"{where}: plant.mujoco.wheel_joints {list(joints)} must be hinge "
                              "joints")
        self._wq = [int(m.jnt_qposadr[j]) for j in ids]
        self._wv = [int(m.jnt_dofadr[j]) for j in ids]
        self._wjnt = ids
        extra = system.n - 3
        if extra not in (0, 2):
            raise ConfigError(f"the MuJoCo plant maps q = [x, y, heading] or [x, y, heading, "
                              f"two wheel angles]; system {system.name!r} has {system.n}")
        self._wheel_coords = extra == 2
        g = geometry(system)
        self._yaw_offset, self._radius, self._half_axle = g.yaw_offset, g.wheel_radius, \
            g.half_axle
        self.slip_names = ("lateral", *system.actuator_names)
        self._disturbed = self.disturbance.kind != "none"
        self._limited = s.max_wheel_speed > 0.0

    # -- state ------------------------------------------------------------------------------
    def reset(self, q0: Array, qd0: Array) -> None:
        """Put the robot at (q, q') on the floor, settled on its contacts; q' should satisfy
        A(q) q' = 0 (rolling without slip)."""
        mj, m, d = self._mj, self.model, self.data
        q0, qd0 = initial_vectors(self.system.n, q0, qd0)
        mj.mj_resetData(m, d)
        self._h = m.opt.timestep
        yaw = float(q0[2]) + self._yaw_offset
        a, qa = self._qadr, d.qpos
        qa[a:a + 3] = (q0[0], q0[1], self._radius)  # the base frame: at the axle, on the wheels
        qa[a + 3:a + 7] = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
        wheels = q0[3:5] if self._wheel_coords else np.zeros(2)
        for adr, angle in zip(self._wq, wheels):
            qa[adr] = angle
        held = qa.copy()
        for _ in range(int(round(SETTLE_S / self._h))):
            mj.mj_step(m, d)
            qa[a:a + 2], qa[a + 3] = held[a:a + 2], held[a + 3]
            qa[a + 6] = held[a + 6]
            norm = math.sqrt(float(qa[a + 3:a + 7] @ qa[a + 3:a + 7]))
            qa[a + 3:a + 7] /= norm
            d.qvel[self._vadr:self._vadr + 2] = 0.0
            d.qvel[self._vadr + 5] = 0.0
            for adr, dof, angle in zip(self._wq, self._wv, wheels):
                qa[adr], d.qvel[dof] = angle, 0.0
        self._set_planar_velocity(qd0)
        d.time = 0.0
        mj.mj_forward(m, d)
        rot = _rotation(*d.qpos[a + 3:a + 7])
        self._wheel_at = [tuple(float(c) for c in rot.T @ (d.xanchor[j] - d.qpos[a:a + 3]))
                          for j in self._wjnt]
        self._yaw = yaw
        self._read()

    def _set_planar_velocity(self, qd0: Array) -> None:
        """x', y', heading rate and the wheels' rates (rolling: (v +- b w) / r)."""
        d, v0 = self.data, self._vadr
        d.qvel[v0:v0 + 2] = qd0[:2]
        w = float(qd0[2])
        quat = d.qpos[self._qadr + 3:self._qadr + 7]
        d.qvel[v0 + 3:v0 + 6] = self._to_local(quat, np.array([0.0, 0.0, w]))
        if self._wheel_coords:
            rates = qd0[3:5]
        else:
            yaw = 2.0 * math.atan2(quat[3], quat[0])
            v = math.cos(yaw) * qd0[0] + math.sin(yaw) * qd0[1]
            b = self._half_axle
            rates = np.array([v + b * w, v - b * w]) / self._radius
        for dof, rate in zip(self._wv, rates):
            d.qvel[dof] = rate

    @staticmethod
    def _to_local(quat: Array, vec: Array) -> Array:
        w, x, y, z = quat
        rot = _rotation(w, x, y, z)
        return rot.T @ vec

    def _read(self) -> None:
        """q, q' and the slip from qpos/qvel (the heading unwrapped across +-pi)."""
        d = self.data
        a, v0 = self._qadr, self._vadr
        pos, vel = d.qpos.tolist(), d.qvel.tolist()
        x, y = pos[a], pos[a + 1]
        w, qx, qy, qz = pos[a + 3:a + 7]
        r00, r01, r02 = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy)
        r10, r11, r12 = 2 * (qx * qy + w * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - w * qx)
        r20, r21, r22 = 2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)
        self._yaw += math.remainder(math.atan2(r10, r00) - self._yaw, 2.0 * math.pi)
        xd, yd = vel[v0], vel[v0 + 1]
        wx, wy, wl = vel[v0 + 3:v0 + 6]
        wz = r20 * wx + r21 * wy + r22 * wl  # the world z of the body's angular velocity
        coords = [x, y, self._yaw - self._yaw_offset]
        rates = [xd, yd, wz]
        if self._wheel_coords:
            coords += [pos[i] for i in self._wq]
            rates += [vel[i] for i in self._wv]
        self.q, self._qd = np.array(coords), np.array(rates)
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        slip = [-s * xd + c * yd]
        for (ax, ay, az), dof in zip(self._wheel_at, self._wv):
            arm_x = r00 * ax + r01 * ay + r02 * az
            arm_y = r10 * ax + r11 * ay + r12 * az
            forward = c * (xd - wz * arm_y) + s * (yd + wz * arm_x)
            slip.append(forward - self._radius * vel[dof])
        self._slip = np.array(slip)

    @property
    def qd(self) -> Array:
        return self._qd

    def slip(self) -> Array:
        """[lateral velocity of the axle midpoint, longitudinal slip of each wheel] in m/s
        (wheel centre's forward speed minus r phi'), named by `slip_names`."""
        return self._slip

    def constraint_residual(self) -> float:
        """max |A(q) q'| of the system's constraints (the exact plant's is round-off)."""
        return float(np.abs(self.system.A(self.q) @ self._qd).max())

    def snapshot(self) -> tuple[Any, ...]:
        mj = self._mj
        spec = mj.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mj.mj_stateSize(self.model, spec))
        mj.mj_getState(self.model, self.data, state, spec)
        return state, self._yaw, self.q, self._qd, self._slip

    def restore(self, state: tuple[Any, ...]) -> None:
        mj = self._mj
        mj.mj_setState(self.model, self.data, state[0], mj.mjtState.mjSTATE_INTEGRATION)
        self._yaw, self.q, self._qd, self._slip = state[1:]

    # -- stepping ---------------------------------------------------------------------------
    def step(self, t: float, dt: float, tau: Vector) -> None:
        """Advance from t to t + dt in equal MuJoCo steps no longer than
        plant.mujoco.timestep, tau held constant, d(t) applied at each step's start."""
        mj, m, d = self._mj, self.model, self.data
        count = max(1, math.ceil(dt / self.settings.timestep - 1e-9))
        h = dt / count
        if h != self._h:
            m.opt.timestep = self._h = h
        tau = [float(v) for v in tau]
        for i, adr in enumerate(self._act):
            d.ctrl[adr] = tau[i]
        bad = d.warning[mj.mjtWarning.mjWARN_BADQACC]
        per_step = self._disturbed or self._limited
        for i in range(count if per_step else 1):
            if self._disturbed:
                self._apply_disturbance(t + i * h)
            if self._limited:
                self._motor_envelope(tau)
            mj.mj_step(m, d, 1 if per_step else count)
            if bad.number:
                self.q = np.full(self.system.n, np.nan)
                self._qd, self._slip = self.q.copy(), np.full(len(self.slip_names), np.nan)
                said = f" (MuJoCo: {WARNINGS[-1].strip()})" if WARNINGS else ""
                raise PlantUnstable(
                    f"MuJoCo became unstable at t = {t + i * h:.4f} s under tau = "
                    f"{np.round(np.asarray(tau, float), 3).tolist()} N m{said}: lower "
                    "controller.torque_limit, plant.mujoco.timestep or the gains")
        self._read()

    def _motor_envelope(self, tau: list[float]) -> None:
        """A DC motor's torque-speed line: the torque driving a wheel the way it turns falls
        linearly to zero at plant.mujoco.max_wheel_speed (braking torque is whole)."""
        d, top = self.data, self.settings.max_wheel_speed
        for adr, dof, command in zip(self._act, self._wv, tau):
            speed = float(d.qvel[dof])
            d.ctrl[adr] = (command * max(0.0, 1.0 - abs(speed) / top) if command * speed > 0
                           else command)

    def _apply_disturbance(self, t: float) -> None:
        """-d(t) as generalized forces: (d_x, d_y) a world force at the axle midpoint (the free
        joint's origin), d_heading a torque about the world z (in the joint's body frame: the
        rotation's third row), d of the wheel angles on the wheel joints."""
        d, v = self.data, self._vadr
        dist = self.disturbance.at(t)
        w, qx, qy, qz = d.qpos[self._qadr + 3:self._qadr + 7].tolist()
        turn = -dist[2]
        frc = d.qfrc_applied
        frc[v:v + 6] = (-dist[0], -dist[1], 0.0, turn * 2 * (qx * qz - w * qy),
                        turn * 2 * (qy * qz + w * qx), turn * (1 - 2 * (qx * qx + qy * qy)))
        if self._wheel_coords:
            for dof, value in zip(self._wv, dist[3:5]):
                frc[dof] = -value


def _complete_urdf(mj: Any, spec: Any, system: NonholonomicSystem, s: MujocoSettings) -> None:
    """What a URDF cannot say, as the generated model has it: a free joint on the base (a
    URDF's root is fixed to the world), a torque motor on each wheel joint, a floor, the
    contact and solver settings of plant.friction and plant.mujoco.*: the wheels' geoms grip
    with plant.friction, every other contact (casters, chassis) is frictionless."""
    base = spec.body(s.base_body)
    if base is not None and not base.joints:
        base.add_freejoint(name="root")
    joints = s.wheel_joints or tuple(f"{a}_joint" for a in system.actuator_names)
    have = {a.name for a in spec.actuators}
    known = {j.name for j in spec.joints}
    for actuator, joint in zip(s.actuators or system.actuator_names, joints):
        if actuator not in have and joint in known:
            spec.add_actuator(name=actuator, target=joint, trntype=mj.mjtTrn.mjTRN_JOINT,
                              gear=[1, 0, 0, 0, 0, 0])
    plane = mj.mjtGeom.mjGEOM_PLANE
    if not any(g.type == plane for g in spec.worldbody.geoms):
        spec.worldbody.add_geom(name="floor", type=plane, size=[0, 0, 0.1])
    wheels = {j.parent.name for j in spec.joints if j.name in joints}
    for geom in spec.geoms:
        geom.friction = list(s.friction)
        geom.solref = list(s.solref)
        geom.condim = s.condim() if geom.parent.name in wheels else 1
    opt = spec.option
    opt.integrator = getattr(mj.mjtIntegrator, f"mjINT_{s.integrator.upper()}")
    opt.cone = getattr(mj.mjtCone, f"mjCONE_{s.cone.upper()}")
    opt.impratio, opt.noslip_iterations = s.impratio, s.noslip_iterations


def _rotation(w: float, x: float, y: float, z: float) -> Array:
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
