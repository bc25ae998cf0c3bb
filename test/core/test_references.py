"""References: values and derivatives agree with finite differences; CSV and spline inputs."""

import numpy as np
import pytest

from nhsmc_ros.core.references import (SplineReference, TabulatedReference, load_csv_reference,
                                        make_reference)

CASES = [
    ("paper", {}),
    ("constant", {"value": [1.0, -2.0]}),
    ("sinusoid", {"amplitude": [1.0, 2.0], "frequency": [0.3, 0.1], "phase": [0.1, 0.0],
                  "offset": [0.5, 0.0]}),
    ("circle", {"radius": 2.0, "frequency": 0.2, "center": [1.0, 1.0]}),
    ("figure8", {"radius": 1.5, "frequency": 0.15}),
    ("spline", {"times": [0.0, 1.0, 2.5, 4.0], "waypoints": [0, 0, 1, 0.5, 2, -1, 3, 0]}),
    ("spline", {"times": [0.0, 1.0, 2.5, 4.0], "waypoints": [0, 0, 1, 0.5, 2, -1, 3, 0],
                "degree": 3}),
]


@pytest.mark.parametrize("kind,kw", CASES)
def test_derivatives_match_finite_differences(kind, kw):
    ref = make_reference(kind, 2, ("y", "theta"), **kw)
    h = 1e-5
    for t in np.linspace(0.05, 3.9, 23):
        z, dz, ddz = ref(t)
        np.testing.assert_allclose(dz, (ref(t + h).zd - ref(t - h).zd) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(ddz, (ref(t + h).zd_dot - ref(t - h).zd_dot) / (2 * h),
                                   atol=1e-4)


def test_paper_reference_values():
    ref = make_reference("paper", 2)
    z, dz, ddz = ref(0.3)
    np.testing.assert_allclose(z, [2 * np.sin(0.6), 0.6])
    np.testing.assert_allclose(dz, [4 * np.cos(0.6), 2.0])
    np.testing.assert_allclose(ddz, [-8 * np.sin(0.6), 0.0])


def test_spline_passes_waypoints_is_c2_and_holds_outside():
    times = [0.0, 1.0, 2.0, 3.5]
    pts = np.array([[0, 0], [1, 2], [0, 1], [2, 2]], float)
    for degree in (3, 5):
        ref = SplineReference(times, pts, degree)
        for t, p in zip(times[1:-1], pts[1:-1]):
            np.testing.assert_allclose(ref(t).zd, p, atol=1e-12)
            # C2: second derivative continuous across a knot
            np.testing.assert_allclose(ref(t - 1e-7).zd_ddot, ref(t + 1e-7).zd_ddot, atol=1e-4)
        np.testing.assert_allclose(ref(10.0).zd, pts[-1], atol=1e-12)
        np.testing.assert_allclose(ref(10.0).zd_dot, 0.0)
        np.testing.assert_allclose(ref(-1.0).zd, pts[0], atol=1e-12)
        np.testing.assert_allclose(ref(1e-9).zd_dot, 0.0, atol=1e-6)
    with pytest.raises(ValueError, match="increasing"):
        SplineReference([0.0, 0.0, 1.0], pts[:3])


def test_csv_reference_derives_missing_derivatives(tmp_path):
    t = np.linspace(0, 4, 401)
    path = tmp_path / "ref.csv"
    rows = ["t,y,theta"] + [f"{a},{np.sin(a)},{0.5 * a * a}" for a in t]
    path.write_text("\n".join(rows) + "\n")
    ref = load_csv_reference(path, ("y", "theta"))
    assert ref.derived == (True, True)
    z, dz, ddz = ref(2.0)
    np.testing.assert_allclose(z, [np.sin(2.0), 2.0], atol=1e-8)
    np.testing.assert_allclose(dz, [np.cos(2.0), 2.0], atol=1e-5)
    np.testing.assert_allclose(ddz, [-np.sin(2.0), 1.0], atol=1e-3)


def test_csv_reference_uses_given_derivatives(tmp_path):
    path = tmp_path / "ref.csv"
    path.write_text("t,y,theta,y_dot,theta_dot\n0,0,0,1,1\n1,1,1,1,1\n2,2,2,1,1\n")
    ref = load_csv_reference(path, ("y", "theta"))
    assert ref.derived == (False, True)
    np.testing.assert_allclose(ref(0.5).zd_dot, [1.0, 1.0])
    assert isinstance(ref, TabulatedReference)


@pytest.mark.parametrize("text,match", [
    ("t,y\n0,0\n1,1\n", "missing column"),
    ("time,y,theta\n0,0,0\n1,1,1\n", "first column"),
    ("t,y,theta\n0,0,0\n1,x,1\n", "could not convert"),
    ("t,y,theta\n0,0,0\n", "needs a header"),
    ("t,y,theta\n1,0,0\n0,1,1\n", "increasing"),
])
def test_csv_errors_are_clear(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_csv_reference(path, ("y", "theta"))


def test_make_reference_errors():
    with pytest.raises(ValueError, match="unknown reference"):
        make_reference("zigzag", 2)
    with pytest.raises(ValueError, match="needs 2 outputs"):
        make_reference("circle", 3)
    with pytest.raises(ValueError, match="waypoint"):
        make_reference("spline", 2, times=[0.0, 1.0], waypoints=[1.0])


def _poly(coefs, t):
    """Value, first and second derivative of an ascending polynomial per output."""
    c = np.asarray(coefs, float)
    powers = np.arange(c.shape[1])
    z = (c * t ** powers).sum(axis=1)
    dz = (c[:, 1:] * powers[1:] * t ** (powers[1:] - 1)).sum(axis=1)
    ddz = (c[:, 2:] * powers[2:] * (powers[2:] - 1) * t ** (powers[2:] - 2)).sum(axis=1)
    return z, dz, ddz


@pytest.mark.parametrize("degree,given", [(5, "pva"), (3, "pv"), (3, "p")])
def test_points_trajectory_reproduces_polynomials_of_its_degree(degree, given):
    from nhsmc_ros.core.references import PointsTrajectory

    rng = np.random.default_rng(degree)
    coefs = rng.normal(size=(2, degree + 1))
    times = np.array([0.0, 0.02, 0.05, 0.07, 0.1, 0.16])
    samples = [_poly(coefs, t) for t in times]
    pos, vel, acc = (np.array([s[k] for s in samples]) for k in range(3))
    traj = PointsTrajectory(times, pos, vel if "v" in given else None,
                            acc if "a" in given else None)
    assert traj.derived == ("v" not in given, "a" not in given)
    for t in np.linspace(0.0, 0.159, 37):
        want = _poly(coefs, t)
        got = traj(t)
        for k in range(3):
            np.testing.assert_allclose(got[k], want[k], rtol=1e-9, atol=1e-9)


def test_points_trajectory_ends_setpoint_and_bad_input():
    from nhsmc_ros.core.references import PointsTrajectory

    traj = PointsTrajectory([1.0, 1.5], [[0.0, 1.0], [2.0, 3.0]], [[1.0, 0.0], [0.0, 0.0]])
    end = traj(7.0)
    assert end.zd.tolist() == [2.0, 3.0] and not end.zd_dot.any() and not end.zd_ddot.any()
    early = traj(1.0 - 1e-9)  # up to one segment before the first point: the first one extended
    np.testing.assert_allclose(early.zd_dot, traj(1.0).zd_dot, atol=1e-6)
    held = traj(-5.0)  # further before: the first point held
    assert held.zd.tolist() == [0.0, 1.0] and not held.zd_dot.any()
    single = PointsTrajectory([0.0], [[4.0, 5.0]], [[1.0, 2.0]])
    assert single(3.0).zd.tolist() == [4.0, 5.0] and single(3.0).zd_dot.tolist() == [1.0, 2.0]
    for times, pos in (([], []), ([0.0, 0.0], [[1.0], [2.0]]), ([0.0, 1.0], [[1.0], [np.nan]])):
        with pytest.raises(ValueError):
            PointsTrajectory(times, pos)


@pytest.mark.parametrize("given", ["pva", "pv", "p", "single"])
def test_points_trajectory_samples_are_its_calls_over_an_array(given):
    """`samples` (the analysis' path) equals `__call__` sample by sample, bit for bit: before
    the first point (extended, then held), on every segment, at the knots, after the end."""
    from nhsmc_ros.core.references import PointsTrajectory

    rng = np.random.default_rng(len(given))
    times = np.array([0.0]) if given == "single" else np.cumsum(rng.uniform(0.01, 0.05, 7))
    pos, vel, acc = (rng.normal(size=(len(times), 2)) for _ in range(3))
    traj = PointsTrajectory(times, pos, vel if given in ("pva", "pv", "single") else None,
                            acc if given == "pva" else None)
    t = np.concatenate([rng.uniform(times[0] - 0.2, times[-1] + 0.1, 300), times,
                        [times[0] - 1.0, times[-1]]])
    zd, zd_dot = traj.samples(t)
    for k, tk in enumerate(t):
        one = traj(float(tk))
        assert zd[k].tolist() == one.zd.tolist() and zd_dot[k].tolist() == one.zd_dot.tolist()


def test_window_samples_over_many_windows_are_their_calls():
    """The analysis evaluates every sample of a batch at once, each from its own window (of
    any number of points, a setpoint among them), bit for bit as a call of that window."""
    from nhsmc_ros.core.references import PointsTrajectory, window_samples

    rng = np.random.default_rng(7)
    windows = []
    for k in range(12):
        n = 1 if k == 3 else int(rng.integers(2, 9))
        times = np.cumsum(rng.uniform(0.01, 0.05, n)) + 0.1 * k
        pos, vel, acc = (rng.normal(size=(n, 2)) for _ in range(3))
        windows.append(PointsTrajectory(times, pos, vel if k % 3 else None,
                                        acc if k % 2 else None))
    which = rng.integers(0, len(windows), 2000)
    t = np.array([rng.uniform(windows[w].t[0] - 0.3, windows[w].t[-1] + 0.1) for w in which])
    zd, zd_dot = window_samples(windows, which, t)
    for k, (w, tk) in enumerate(zip(which.tolist(), t.tolist())):
        one = windows[w](tk)
        assert zd[k].tolist() == one.zd.tolist() and zd_dot[k].tolist() == one.zd_dot.tolist()


def test_points_trajectory_windows_track_the_generator():
    """20 ms windows of 26 points, as the reference node sends them, reproduce z_d."""
    from nhsmc_ros.core.references import PointsTrajectory

    ref = make_reference("paper", 2, ("y", "theta"))
    worst = 0.0
    for first in (0.0, 0.44, 3.0):
        times = first + 0.02 * np.arange(26)
        samples = [ref(t) for t in times]
        traj = PointsTrajectory(times, *(np.array([s[k] for s in samples]) for k in range(3)))
        for t in np.linspace(first, first + 0.02, 21):
            for k in range(3):
                worst = max(worst, np.abs(traj(t)[k] - ref(t)[k]).max())
    assert worst < 1e-7, worst
