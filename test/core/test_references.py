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
