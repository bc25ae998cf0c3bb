"""Core benchmark: one law-(14) step (fast path, general path, look-ahead outputs) and one step
of each other law against plain baselines measured in the same run, the paper's 10 s run at
1 kHz with RK4, the cost of splicing a long path into a navigation reference, and one 1 ms
plant period on the exact plant and on MuJoCo (when the mujoco package is installed).

    python benchmarks/bench_core.py
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.controller import TrackingController
from nhsmc_ros.core.simulation import simulate
from nhsmc_ros.core.navigation import NavigationReference, NavigationSettings
from nhsmc_ros.core.systems import DifferentialDriveRobot, make_system, with_output


def per_call_us(fn, n: int = 20000, repeats: int = 7) -> float:
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        runs.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(runs)


def plain_float_law(y, th, vy, w, yd, thd, vyd, wd):
    """Baseline: law (14) for the Section IV robot, bare floats, no checks or diagnostics."""
    e1, e2 = y - yd, th - thd
    s1, s2 = vy - vyd + 4.0 * e1, w - wd + 4.0 * e2
    g = 25.0 / (math.sqrt(s1 * s1 + s2 * s2) * 5.0 + 0.1)
    u1 = -10.0 * s1 - g * s1 - 2.0 * ((s1 > 0) - (s1 < 0))
    u2 = -10.0 * s2 - g * s2 - 2.0 * ((s2 > 0) - (s2 < 0))
    a = 0.5 * math.cos(th) * u1
    return a + 0.5 * u2, a - 0.5 * u2


LAM, K, KD = np.diag([4.0, 4.0]), np.diag([10.0, 10.0]), np.diag([2.0, 2.0])


def plain_numpy_law(q, qd, zd, zd1):
    """Baseline: law (14) with numpy, bare (no checks, limits or diagnostics)."""
    e = q[1:] - zd
    s = qd[1:] - zd1 + LAM @ e
    u = -K @ s - s * 25.0 / (np.linalg.norm(s) * 5.0 + 0.1) - KD @ np.sign(s)
    c = math.cos(q[2])
    return np.array([0.5 * c * u[0] + 0.5 * u[1], 0.5 * c * u[0] - 0.5 * u[1]])


def estimator_steps() -> dict[str, float]:
    """One step of config/robot/diffbot.yaml's law (diffdrive, look-ahead) through each
    estimator, states 1 ms apart (an estimator answers a repeated time from its cache)."""
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.resources import package_file

    base = load_params_file(package_file("config/robot/diffbot.yaml"))
    out = {}
    for name, extra in (("none", {}), ("kalman", {}), ("kalman, no model", {
            "controller.estimator.model": False}), ("kalman with q'", {
            "controller.estimator.qd_std": [0.01]}), ("levant", {})):
        kind = name.split(",")[0].split()[0]
        c = scenario_from_params({**base, "controller.estimator.type": kind,
                                  **extra}).controller()
        q, qd, z = np.zeros(5), np.zeros(5), np.zeros(2)
        clock = iter(range(10 ** 9))
        out[name] = per_call_us(lambda c=c: c.step(next(clock) * 1e-3, q, qd, z, z, z), n=3000)
    return out


def main() -> None:
    sc = scenario_from_params({})
    ctrl = sc.controller()
    q, qd = np.array([0.1, 0.2, 0.3]), np.array([-0.1, 0.3, 0.5])
    zd, zd1, zd2 = np.array([0.2, 0.1]), np.array([4.0, 2.0]), np.array([-1.0, 0.0])
    base_float = per_call_us(lambda: plain_float_law(0.2, 0.3, 0.3, 0.5, 0.2, 0.1, 4.0, 2.0))
    base_numpy = per_call_us(lambda: plain_numpy_law(q, qd, zd, zd1), n=5000)
    fast = per_call_us(lambda: ctrl.step(1.0, q, qd, zd, zd1, zd2))
    general = per_call_us(lambda: ctrl.step_general(1.0, q, qd, zd, zd1, zd2), n=5000)
    dd = TrackingController(DifferentialDriveRobot())
    q5 = np.zeros(5)
    qd5 = DifferentialDriveRobot().S(q5) @ np.array([1.0, 2.0])
    general_dd = per_call_us(lambda: dd.step(1.0, q5, qd5, zd, zd1, zd2), n=5000)
    lookahead = {}
    for kind in ("wmr", "diffdrive"):
        point = TrackingController(with_output(make_system(kind), "lookahead", 0.3))
        qp = np.zeros(point.system.n)
        qp[:3] = [0.1, 0.2, 0.3]
        qdp = point.system.S(qp) @ np.array([0.5, 0.4])
        lookahead[kind] = per_call_us(lambda c=point, a=qp, b=qdp: c.step(1.0, a, b, zd, zd1,
                                                                           zd2), n=5000)
    laws = {}
    for law, extra in (("super_twisting", {}), ("smc + adaptive eta", {
            "controller.smc.eta_mode": "adaptive"}), ("pid", {}), ("computed_torque", {})):
        params = {"controller.law": law.split()[0], **extra}
        c = scenario_from_params(params).controller()
        laws[law] = per_call_us(lambda c=c: c.step(1.0, q, qd, zd, zd1, zd2), n=5000)
    estimators = estimator_steps()
    nav = NavigationReference(with_output(make_system("diffdrive"), "lookahead", 0.2),
                              NavigationSettings())
    nav.start(0.0, np.zeros(5))
    theta = np.linspace(0.0, 3.0 * math.pi, 400)
    long_path = np.column_stack([2.0 * theta, 4.0 * np.sin(theta)])  # 31 m, 400 poses
    splices = []
    for k in range(5):
        t0 = time.perf_counter()
        nav.on_path(1.0 + k, long_path)
        splices.append((time.perf_counter() - t0) * 1e3)
    sample = per_call_us(lambda: nav(7.0), n=2000)
    walls = []
    for _ in range(5):
        plant = sc.plant()
        t0 = time.perf_counter()
        simulate(ctrl, plant, sc.reference, sc.duration, sc.rate)
        walls.append(time.perf_counter() - t0)
    print(f"baseline plain-float law (14):                {base_float:7.2f} us")
    print(f"baseline plain-numpy law (14):                {base_numpy:7.2f} us")
    print(f"controller step, Section IV fast path:        {fast:7.2f} us "
          f"({fast / base_float:.1f}x plain float; target <= 2 us)")
    print(f"controller step, general path (wmr):          {general:7.2f} us "
          f"({general / base_numpy:.1f}x plain numpy; target <= 20 us)")
    print(f"controller step, general path (diffdrive):    {general_dd:7.2f} us")
    print(f"paper run, 10 s at 1 kHz, RK4 (median of 5):  {statistics.median(walls):7.3f} s wall "
          "(target <= 0.5 s)")
    for kind, us in lookahead.items():
        print(f"controller step, look-ahead output ({kind}): {us:7.2f} us "
              f"({us / general:.1f}x the general path on wmr's own outputs)")
    for law, us in laws.items():
        print(f"controller step, {law + ' (wmr):':<30}{us:7.2f} us "
              f"({us / general:.1f}x law (14)'s general path)")
    for name, us in estimators.items():
        print(f"controller step, diffbot, estimator {name + ':':<24}{us:7.2f} us "
              f"({us - estimators['none']:+.1f} us over none)")
    print(f"navigation: a 31 m path of 400 poses spliced in: {statistics.median(splices):7.1f} ms"
          f" (median of 5); one z_d sample: {sample:.1f} us")
    plant_periods()


def plant_periods() -> None:
    """One 1 ms period of each plant (the torque held), as plant_node integrates it."""
    try:
        import mujoco  # noqa: F401
    except ImportError:
        print("MuJoCo plant: not measured (the mujoco package is not installed)")
        return
    for kind in ("wmr", "diffdrive"):
        costs = {}
        for engine in ("exact", "mujoco"):
            plant = scenario_from_params({"system.type": kind, "plant.engine": engine}).plant()
            tau = np.array([0.3, 0.2])
            costs[engine] = per_call_us(lambda p=plant: p.step(0.0, 1e-3, tau), n=2000)
        print(f"plant period of 1 ms ({kind}): exact {costs['exact']:6.1f} us, MuJoCo "
              f"{costs['mujoco']:6.1f} us ({costs['mujoco'] / costs['exact']:.1f}x; two 0.5 ms "
              "MuJoCo steps and the state read back)")
    sc = scenario_from_params({"system.type": "diffdrive", "plant.engine": "mujoco"})
    walls = []
    for _ in range(3):
        ctrl, plant = sc.controller(), sc.plant()
        t0 = time.perf_counter()
        simulate(ctrl, plant, sc.reference, sc.duration, sc.rate)
        walls.append(time.perf_counter() - t0)
    print(f"diffdrive run on MuJoCo, 10 s at 1 kHz (median of 3): {statistics.median(walls):.3f}"
          " s wall")


if __name__ == "__main__":
    main()
