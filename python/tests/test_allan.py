# vgyro.allan against an independent plain-numpy implementation of the Allan deviation as allantools
# defines it for rate ("freq") data: phase x = T * cumsum(y) with x_0 = 0, second differences
# x_{i+2m} - 2 x_{i+m} + x_i, AVAR = sum(d^2) / (2 n tau^2) with
#   overlapping (allantools.oadev):    every i = 0 .. N - 2m       (n = N - 2m + 1)
#   non-overlapping (allantools.adev): i = 0, m, 2m, ... with i + 2m <= N  (n = floor(N/m) - 1)
# The library computes cluster means instead (calib/allan.h); the two routes agree to rounding.
# Tolerance 1e-9 relative (the issue's): the phase route loses about eps * |x| / |d| to cancellation,
# |x| ~ sqrt(N) sigma and |d| >= sigma, i.e. ~ 1e-16 * 300 = 3e-14 here, so 1e-9 leaves a wide margin
# and any definitional difference (a term more or less: >= 1/n ~ 1e-5) fails it.
import math

import numpy as np
import pytest

import vgyro


def reference_avar(y, T, m, overlapping):
    """Allan variance of rate samples y (1-D) at cluster size m, by the phase route (allantools' formulas)."""
    n_rate = len(y)
    x = np.concatenate([[0.0], np.cumsum(y) * T])  # phase, N + 1 points
    stride = 1 if overlapping else m
    d0 = x[0:n_rate + 1 - 2 * m:stride]
    d1 = x[m:n_rate + 1 - m:stride]
    d2 = x[2 * m::stride]
    n = min(len(d0), len(d1), len(d2))
    d = d2[:n] - 2.0 * d1[:n] + d0[:n]
    tau = m * T
    return float(np.dot(d, d)) / (2.0 * n * tau * tau), n


def white_plus_walk(n, g, seed, T):
    r = np.random.default_rng(seed)
    white = r.normal(0.0, 1e-3, size=(n, g))
    walk = np.cumsum(r.normal(0.0, 2e-6, size=(n, g)), axis=0)
    return 0.01 + white + walk  # a constant offset too: the estimators must not care


@pytest.mark.parametrize("estimator,overlapping", [("overlapping", True), ("nonoverlapping", False)])
@pytest.mark.parametrize("taus", ["octave", "decade", "3,5,7,100,1234,12345"])
def test_allan_matches_numpy_reference(estimator, overlapping, taus):
    T = 0.01
    y = white_plus_walk(50_001, 3, seed=11, T=T)
    a = vgyro.allan(y, T, estimator=estimator, taus=taus)
    assert a.estimator == estimator
    assert len(a.m) > 3
    for k, m in enumerate(a.m):
        for i in range(3):
            ref, n = reference_avar(y[:, i], T, int(m), overlapping)
            assert a.count[k] == n
            assert a.avar_rad2_per_s2[k, i] == pytest.approx(ref, rel=1e-9, abs=0)
            assert a.adev_rad_s[k, i] == pytest.approx(math.sqrt(ref), rel=1e-9, abs=0)
        assert a.tau_s[k] == pytest.approx(m * T, rel=1e-15)
    # INTERFACES.md names are the same arrays.
    np.testing.assert_array_equal(a.avar, a.avar_rad2_per_s2)
    np.testing.assert_array_equal(a.adev, a.adev_rad_s)


def test_allan_taus_in_seconds_and_1d_input():
    T = 0.5
    y = white_plus_walk(4000, 1, seed=3, T=T)[:, 0]
    a = vgyro.allan(y, T, taus=[0.5, 1.5, 50.0], estimator="overlapping")
    np.testing.assert_array_equal(a.m, [1, 3, 100])
    for k, m in enumerate([1, 3, 100]):
        assert a.avar[k, 0] == pytest.approx(reference_avar(y, T, m, True)[0], rel=1e-9, abs=0)
    with pytest.raises(ValueError, match="integer multiple"):
        vgyro.allan(y, T, taus=[0.7])


def test_allan_covariance_matrix():
    # AC_ij is the Allan variance identity: AV(y_i + y_j) = AV_i + AV_j + 2 AC_ij (bilinear estimator).
    T = 1.0
    y = white_plus_walk(20_000, 3, seed=5, T=T)
    a = vgyro.allan(y, T, covariance=True, estimator="overlapping")
    acov = a.acov_rad2_per_s2
    assert acov.shape == (len(a.m), 3, 3)
    for k, m in enumerate(a.m):
        np.testing.assert_allclose(np.diag(acov[k]), a.avar[k], rtol=1e-12)
        s01 = reference_avar(y[:, 0] + y[:, 1], T, int(m), True)[0]
        ac01 = 0.5 * (s01 - a.avar[k, 0] - a.avar[k, 1])
        assert acov[k, 0, 1] == pytest.approx(ac01, rel=1e-7, abs=1e-9 * (a.avar[k, 0] + a.avar[k, 1]))
        assert acov[k, 0, 1] == acov[k, 1, 0]
    assert vgyro.allan(y, T).acov_rad2_per_s2 is None


def test_allan_bounds_bracket_and_edf_follow_theory():
    # Bounds bracket the estimate; on white noise the overlapping edf at m = 1 is close to the count
    # (consecutive differences are correlated, so edf < count), and edf falls as m grows.
    y = np.random.default_rng(2).normal(0.0, 1.0, size=(100_000, 2))
    a = vgyro.allan(y, 1.0)
    assert np.all(a.adev_lo_rad_s < a.adev_rad_s) and np.all(a.adev_rad_s < a.adev_hi_rad_s)
    assert np.all(np.diff(a.edf[:, 0]) < 0)
    assert 0.3 * a.count[0] < a.edf[0, 0] < a.count[0]
    # White noise: AVAR(m) = sigma^2 / m; within 4 model standard deviations at every scale.
    theory = 1.0 / a.m
    z = (a.avar[:, 0] - theory) / a.avar_sigma_rad2_per_s2[:, 0]
    assert np.all(np.abs(z) < 4.0), z


def test_allan_angle_input_equals_rate_input():
    T = 0.1
    y = white_plus_walk(10_000, 2, seed=8, T=T)
    angle = np.vstack([np.zeros((1, 2)), np.cumsum(y, axis=0) * T])
    a_rate = vgyro.allan(y, T, taus="decade")
    a_angle = vgyro.allan(angle, T, taus="decade", input="angle")
    np.testing.assert_array_equal(a_rate.m, a_angle.m)
    np.testing.assert_allclose(a_angle.avar, a_rate.avar, rtol=1e-9)
