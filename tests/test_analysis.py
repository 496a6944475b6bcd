"""eyesim.analysis recovers known parameters from synthetic data."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize

from eyesim import analysis, rotations
from eyesim.trajectory import Trajectory


def make_traj(t: np.ndarray, rotvec_rad: np.ndarray, diverged=None) -> Trajectory:
    """A Trajectory whose orientations are the given rotation vectors (N, T+1, 3), rad."""
    n, m, _ = rotvec_rad.shape
    return Trajectory(
        t=t,
        quat=rotations.rotvec_to_quat(rotvec_rad),
        omega=np.zeros((n, m, 3)),
        u=np.zeros((n, m, 3)),
        length=np.zeros((n, m, 6)),
        tension=np.zeros((n, m, 6)),
        diverged=diverged,
    )


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1], clipped outside."""
    tau = np.clip(tau, 0.0, 1.0)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


# --------------------------------------------------------------------------- main sequence


def test_main_sequence_recovers_vmax_and_c():
    rng = np.random.default_rng(0)
    vmax, c = 600.0, 10.0
    a = rng.uniform(2.0, 45.0, 300)
    v = vmax * (1 - np.exp(-a / c)) + rng.normal(0.0, 15.0, a.size)
    fit = analysis.fit_main_sequence(a, v)
    assert fit["reason"] is None
    assert fit["vmax_ci"][0] < vmax < fit["vmax_ci"][1]
    assert fit["c_ci"][0] < c < fit["c_ci"][1]
    assert fit["vmax"] == pytest.approx(vmax, rel=0.02)
    assert fit["c"] == pytest.approx(c, rel=0.05)
    assert fit["r2"] > 0.95
    assert fit["n"] == 300


def test_main_sequence_ci_width_scales_with_noise():
    rng = np.random.default_rng(1)
    a = rng.uniform(2.0, 45.0, 200)
    clean = 500 * (1 - np.exp(-a / 8.0))
    e = rng.normal(0.0, 1.0, a.size)
    w1 = np.diff(analysis.fit_main_sequence(a, clean + 5 * e)["vmax_ci"])[0]
    w2 = np.diff(analysis.fit_main_sequence(a, clean + 20 * e)["vmax_ci"])[0]
    assert w2 / w1 == pytest.approx(4.0, rel=0.1)


@pytest.mark.parametrize(
    "a, v",
    [
        ([], []),
        ([5.0, 10.0], [200.0, 300.0]),
        ([np.nan] * 10, [1.0] * 10),
        ([10.0] * 10, [300.0] * 10),
        ([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [np.inf, np.nan, 1.0, np.nan, -np.inf, 2.0]),
    ],
)
def test_main_sequence_bad_data_returns_nan_with_reason(a, v):
    fit = analysis.fit_main_sequence(np.array(a), np.array(v))
    assert np.isnan(fit["vmax"]) and np.isnan(fit["c"])
    assert isinstance(fit["reason"], str)


def test_saturation_ratio_limits():
    # linear law (C -> infinity) gives 40/10 = 4; an instantly saturated law gives 1
    assert analysis.saturation_ratio(500.0, 1e6) == pytest.approx(4.0, rel=1e-4)
    assert analysis.saturation_ratio(500.0, 0.1) == pytest.approx(1.0, abs=1e-12)
    # direct evaluation at C = 10: (1 - e^-4) / (1 - e^-1)
    assert analysis.saturation_ratio(500.0, 10.0) == pytest.approx(
        0.9816843611 / 0.6321205588, rel=1e-9
    )
    assert np.isnan(analysis.saturation_ratio(np.nan, 10.0))


# --------------------------------------------------------------------------- Listing's plane


def test_plane_fit_recovers_coefficients_and_thickness():
    rng = np.random.default_rng(2)
    n = 20000
    y, z = rng.uniform(-30, 30, (2, n))
    a0, a1, a2, sd = 0.3, 0.05, -0.02, 0.7
    x = a0 + a1 * y + a2 * z + rng.normal(0.0, sd, n)
    v = np.stack([x, y, z], axis=-1).reshape(100, 200, 3)  # any leading shape
    fit = analysis.listing_plane_fit(v)
    assert fit["reason"] is None and fit["n"] == n
    assert fit["thickness"] == pytest.approx(sd, rel=0.03)
    assert fit["a0"] == pytest.approx(a0, abs=0.03)
    assert fit["a1"] == pytest.approx(a1, abs=2e-3)
    assert fit["a2"] == pytest.approx(a2, abs=2e-3)
    # tilt: angle between plane normal and x axis, from the cross and dot products
    normal = np.array([1.0, -a1, -a2])
    tilt = np.degrees(np.arctan2(np.linalg.norm(np.cross(normal, [1, 0, 0])), normal[0]))
    assert fit["tilt_deg"] == pytest.approx(tilt, abs=0.15)


def test_plane_fit_degenerate():
    assert isinstance(analysis.listing_plane_fit(np.zeros((2, 3)))["reason"], str)
    line = np.stack([np.zeros(10), np.arange(10.0), np.zeros(10)], axis=-1)  # no z spread
    fit = analysis.listing_plane_fit(line)
    assert np.isnan(fit["thickness"]) and isinstance(fit["reason"], str)


def _torsional_batch(rng, n=40, m=51, ecc_deg=5.0, rx_mean=0.3, rx_sd=0.4):
    """Small orientations with known torsion distribution (axis * angle degrees)."""
    t = np.linspace(0.0, 0.1, m)
    yz = rng.uniform(-ecc_deg, ecc_deg, (n, m, 2))
    rx = rx_mean + rx_sd * rng.standard_normal((n, m))
    v = np.radians(np.concatenate([rx[..., None], yz], axis=-1))
    return t, v, rx


def test_table1_row_torsion_and_means():
    rng = np.random.default_rng(3)
    t, v, rx = _torsional_batch(rng)
    n = v.shape[0]
    diverged = np.zeros(n, bool)
    diverged[:3] = True
    v[:3] = np.radians(50.0)  # garbage in diverged saccades must not count
    traj = make_traj(t, v, diverged)
    acc = rng.uniform(0, 1, n)
    settle = rng.uniform(0.1, 0.5, n)
    settle[5] = np.nan  # an unsettled saccade: mean over finite values
    over = rng.uniform(0, 3, n)
    energy = rng.uniform(1, 5, n)
    row = analysis.table1_row(acc, settle, over, energy, traj)

    good = ~diverged
    assert row["n_saccades"] == n - 3
    assert row["n_diverged"] == 3
    assert row["accuracy_error_deg"] == pytest.approx(acc[good].mean())
    assert row["settling_time_s"] == pytest.approx(np.nanmean(settle[good]))
    assert row["overshoot_pct"] == pytest.approx(over[good].mean())
    assert row["energy"] == pytest.approx(energy[good].mean())
    # fixed plane r_x = 0: mean / SD of the torsion we put in
    assert row["listing_mean_deg"] == pytest.approx(rx[good].mean(), abs=1e-9)
    assert row["listing_sd_deg"] == pytest.approx(rx[good].std(ddof=1), rel=1e-9)
    # no correlation with (y, z) was built in, so the fitted plane's SD is the same SD
    assert row["listing_fit_sd_deg"] == pytest.approx(0.4, rel=0.05)
    assert row["listing_endpoint_sd_deg"] == pytest.approx(0.4, rel=0.3)
    # Euler-Rodrigues "degrees" (tan(theta/2) n 180/pi) are about half, for small angles
    for a, b in [("listing_mean_er_deg", "listing_mean_deg"), ("listing_sd_er_deg",
                 "listing_sd_deg"), ("listing_fit_sd_er_deg", "listing_fit_sd_deg"),
                 ("listing_endpoint_sd_er_deg", "listing_endpoint_sd_deg")]:  # fmt: skip
        assert row[a] / row[b] == pytest.approx(0.5, rel=0.01)
    for key in analysis.PAPER_TABLE1["full"]:
        assert key in row


def test_listing_plane_endpoints_and_units():
    rng = np.random.default_rng(4)
    t, v, _ = _torsional_batch(rng, n=500, m=11, rx_sd=0.2)
    ends = rng.uniform(-5, 5, (500, 2))
    v[:, -1, 0] = np.radians(0.1 * ends[:, 0] + 0.6 * rng.standard_normal(500))
    v[:, -1, 1:] = np.radians(ends)
    traj = make_traj(t, v)
    fit = analysis.listing_plane(traj, unit="rotvec", which="endpoints")
    assert fit["n"] == 500
    assert fit["a1"] == pytest.approx(0.1, abs=0.03)
    assert fit["thickness"] == pytest.approx(0.6, rel=0.1)
    er = analysis.listing_plane(traj, unit="er", which="endpoints")
    assert er["thickness"] / fit["thickness"] == pytest.approx(0.5, rel=0.01)
    with pytest.raises(ValueError):
        analysis.listing_plane(traj, unit="deg")
    with pytest.raises(ValueError):
        analysis.listing_plane(traj, which="middle")


def test_transient_torsion_pure_torsional_rotation():
    t = np.linspace(0.0, 0.2, 401)
    theta0 = np.radians([0.5, -2.0, 10.0])
    bump = np.radians([1.5, 0.7, 20.0])
    # r_x(t) = theta0 + bump * sin(pi t / 0.2): peak change = bump, at t = 0.1
    theta = theta0[:, None] + bump[:, None] * np.sin(np.pi * t / 0.2)[None, :]
    v = np.zeros((3, t.size, 3))
    v[..., 0] = theta
    tt = analysis.transient_torsion(make_traj(t, v))
    # through quaternions and back (a few ulp of the 10-30 deg angles, relative to bumps of
    # 0.7 deg at least): round-off of order 1e-15; 1e-9 leaves six orders for any libm
    np.testing.assert_allclose(tt["deg"], np.degrees(bump), rtol=1e-9)
    # about x alone, the ER vector is tan(theta/2) along x
    er = np.degrees(np.tan((theta0 + bump) / 2) - np.tan(theta0 / 2))
    np.testing.assert_allclose(tt["er_deg"], er, rtol=1e-9)


# --------------------------------------------------------------------------- duration, skewness


def _gamma_speed(t, t0, tau, k, peak):
    """Skewed profile peak ((t - t0) / (k tau))^k exp(k - (t - t0) / tau); peak at t0 + k tau."""
    x = np.clip(t - t0, 0.0, None)
    return peak * (x / (k * tau)) ** k * np.exp(k - x / tau)


@pytest.mark.parametrize("threshold", [30.0, 50.0])
@pytest.mark.parametrize("dt, tol", [(1e-4, 1e-5), (1e-3, 1e-4)])
def test_duration_and_skewness_of_gamma_profile(threshold, dt, tol):
    t = np.arange(0.0, 0.3, dt)
    # onsets and peaks off the sample grid, so the peak time needs sub-sample refinement
    params = [(0.0103, 0.01, 2.0, 400.0), (0.0207, 0.006, 3.0, 250.0), (0.0011, 0.015, 1.5, 600.0)]
    speed = np.stack([_gamma_speed(t, *p) for p in params])
    dur = analysis.velocity_threshold_duration(t, speed, threshold)
    skew = analysis.skewness(t, speed, threshold)
    for i, (t0, tau, k, peak) in enumerate(params):
        tp = t0 + k * tau

        def f(x, p=(t0, tau, k, peak)):
            return _gamma_speed(np.array(x), *p) - threshold

        on = optimize.brentq(f, t0 + 1e-12, tp)
        off = optimize.brentq(f, tp, t0 + 50 * tau)
        assert dur[i] == pytest.approx(off - on, abs=tol)
        # a whole-sample peak time would be off by up to dt / 2 / duration (~1e-2 at 1 ms)
        assert skew[i] == pytest.approx((tp - on) / (off - on), abs=20 * tol)


def test_duration_nan_when_not_crossing():
    t = np.linspace(0.0, 0.1, 101)
    low = np.full(t.size, 10.0)  # never above threshold
    ramp = np.linspace(0.0, 100.0, t.size)  # never comes back down
    d = analysis.velocity_threshold_duration(t, np.stack([low, ramp]), 30.0)
    assert np.isnan(d).all()
    assert np.isnan(analysis.skewness(t, low, 30.0)).all()
    # a 1-D speed trace gives a length-1 result
    tri = np.interp(t, [0.0, 0.03, 0.08], [0.0, 300.0, 0.0])
    d1 = analysis.velocity_threshold_duration(t, tri, 30.0)
    on, off = 0.03 * 30 / 300, 0.08 - 0.05 * 30 / 300
    assert d1.shape == (1,) and d1[0] == pytest.approx(off - on, abs=1e-9)


def test_fit_duration_recovers_line():
    rng = np.random.default_rng(5)
    a = rng.uniform(2, 40, 200)
    d = (22.0 + 2.5 * a + rng.normal(0.0, 3.0, a.size)) / 1e3  # seconds
    fit = analysis.fit_duration(a, d)
    assert fit["reason"] is None
    assert fit["d0_ci"][0] < 22.0 < fit["d0_ci"][1]
    assert fit["d_ci"][0] < 2.5 < fit["d_ci"][1]
    ref = np.polyfit(a, d * 1e3, 1)
    # two least-squares solvers on a well-conditioned line fit (condition number ~100): they
    # agree to ~1e-14 on any LAPACK; 1e-9 leaves five orders
    assert fit["d_ms_per_deg"] == pytest.approx(ref[0], rel=1e-9)
    assert fit["d0_ms"] == pytest.approx(ref[1], rel=1e-9)
    assert isinstance(analysis.fit_duration([1.0, 2.0], [0.02, 0.03])["reason"], str)


def test_fit_duration_ci_coverage_small_samples():
    """95% intervals from few points must use the t distribution (a normal one covers ~88%)."""
    rng = np.random.default_rng(7)
    a = np.array([5.0, 10.0, 15.0, 20.0, 25.0, 30.0])
    hits = 0
    trials = 2000
    for _ in range(trials):
        d = (22.0 + 2.5 * a + rng.normal(0.0, 3.0, a.size)) / 1e3
        lo, hi = analysis.fit_duration(a, d)["d_ci"]
        hits += lo < 2.5 < hi
    assert hits / trials == pytest.approx(0.95, abs=0.015)


def test_fit_skewness_slope_and_bins():
    rng = np.random.default_rng(6)
    a = rng.uniform(1, 50, 400)
    k = 0.5 - 0.006 * a + rng.normal(0.0, 0.02, a.size)
    k[::50] = np.nan
    fit = analysis.fit_skewness(a, k)
    assert fit["slope_ci"][0] < -0.006 < fit["slope_ci"][1]
    assert fit["intercept_ci"][0] < 0.5 < fit["intercept_ci"][1]
    small = (a <= 10) & np.isfinite(k)
    large = (a >= 30) & np.isfinite(k)
    assert fit["n_small"] == small.sum() and fit["n_large"] == large.sum()
    # expected bin means from the line evaluated at the bins' mean amplitudes
    assert fit["mean_small"] == pytest.approx(0.5 - 0.006 * a[small].mean(), abs=0.01)
    assert fit["mean_large"] == pytest.approx(0.5 - 0.006 * a[large].mean(), abs=0.01)


# --------------------------------------------------------------------------- cross-coupling


def _straight_obliques(vertical_deg, horizontal_deg=20.0, d_ref=0.05, dt=2e-4):
    """Straight saccades along a line in rotation-vector space, minimum-jerk profile.

    The duration grows in proportion to the amplitude, so every saccade has the same vector
    peak velocity (the condition under which components scale as cos / sin of direction).
    """
    t = np.arange(0.0, 0.15, dt)
    vertical_deg = np.asarray(vertical_deg, float)
    amp = np.hypot(horizontal_deg, vertical_deg)
    dur = d_ref * amp / horizontal_deg
    s = min_jerk((t[None, :] - 0.005) / dur[:, None])
    end = np.radians(
        np.stack([np.zeros_like(amp), vertical_deg, np.full_like(amp, horizontal_deg)], -1)
    )
    return make_traj(t, s[..., None] * end[:, None, :]), dur


def test_component_peak_velocities_min_jerk():
    vert = np.array([-30.0, -10.0, 0.0, 15.0, 30.0])
    traj, dur = _straight_obliques(vert)
    pv = analysis.component_peak_velocities(traj)
    # minimum-jerk peak speed is 15/8 amplitude / duration
    np.testing.assert_allclose(pv["horizontal"], 1.875 * 20.0 / dur, rtol=2e-3)
    np.testing.assert_allclose(pv["vertical"], 1.875 * np.abs(vert) / dur, rtol=2e-3, atol=1e-9)


def test_cross_coupling_straight_obliques_is_cosine():
    vert = np.linspace(-30.0, 30.0, 13)
    traj, _ = _straight_obliques(vert)
    hpv = analysis.component_peak_velocities(traj)["horizontal"]
    cc = analysis.cross_coupling(hpv, vert, 20.0)
    direction = np.arctan2(vert, 20.0)
    np.testing.assert_allclose(cc["relative"], np.cos(direction), atol=1e-2)
    np.testing.assert_allclose(cc["direction_deg"], np.degrees(direction))
    assert cc["nearer"] == "cos"
    assert cc["rms_to_cos"] < 1e-2 < cc["rms_to_one"]


def test_cross_coupling_independent_generators():
    vert = np.linspace(-30.0, 30.0, 7)
    cc = analysis.cross_coupling(np.full(7, 300.0), vert)
    np.testing.assert_allclose(cc["relative"], 1.0)
    assert cc["nearer"] == "one" and cc["rms_to_one"] == 0.0


def test_cross_coupling_interpolates_reference_and_sorts():
    vert = np.array([10.0, -5.0, 5.0, -10.0, 20.0])  # no 0; unsorted
    hpv = 100.0 + 2.0 * vert  # linear, so the interpolated reference at 0 is exactly 100
    cc = analysis.cross_coupling(hpv, vert)
    np.testing.assert_allclose(cc["vertical_deg"], np.sort(vert))
    np.testing.assert_allclose(cc["relative"], (100.0 + 2.0 * np.sort(vert)) / 100.0)
    # 0 not bracketed: no reference
    bad = analysis.cross_coupling([100.0, 90.0], [5.0, 10.0])
    assert np.isnan(bad["relative"]).all() and isinstance(bad["reason"], str)
    assert bad["nearer"] == "n/a"


# --------------------------------------------------------------------------- verdict, constants


def test_verdict_edges():
    assert analysis.verdict(1.3, 1.3, 1.6) == "inside"
    assert analysis.verdict(1.6, 1.3, 1.6) == "inside"
    assert analysis.verdict(1.2999, 1.3, 1.6) == "outside"
    assert analysis.verdict(1.6001, 1.3, 1.6) == "outside"
    assert analysis.verdict(np.nan, 1.3, 1.6) == "n/a"
    assert analysis.verdict(None, 1.3, 1.6) == "n/a"
    assert analysis.verdict(np.inf, 1.3, 1.6) == "outside"
    assert analysis.verdict(np.float32(1.5), 1.3, 1.6) == "inside"


def test_reference_tables_shape():
    assert set(analysis.PAPER_TABLE1) == {"full", "no_force", "no_overshoot", "no_energy"}
    cols = {"accuracy_error_deg", "settling_time_s", "listing_mean_deg", "listing_sd_deg",
            "overshoot_pct", "energy"}  # fmt: skip
    for row in analysis.PAPER_TABLE1.values():
        assert set(row) == cols
    for low, high in analysis.HUMAN_BAND.values():
        assert low < high


def test_straightness_of_straight_bent_and_l_shaped_paths():
    from eyesim.analysis import straightness
    from eyesim.trajectory import Trajectory

    t = np.linspace(0.0, 1.0, 201)
    s = 0.5 - 0.5 * np.cos(np.pi * t)  # 0 -> 1
    straight = np.stack([0.2 * s, 0.2 * s], -1)
    l_shape = np.stack([0.2 * np.clip(2 * s, 0, 1), 0.2 * np.clip(2 * s - 1, 0, 1)], -1)
    paths = np.stack([straight, l_shape])  # (2, T, 2) as (r_y, r_z) rad
    rotvec = np.concatenate([np.zeros(paths.shape[:-1] + (1,)), paths], -1)
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    axis = rotvec / np.maximum(angle, 1e-12)
    quat = np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], -1)
    z = np.zeros(quat.shape[:-1] + (3,))
    traj = Trajectory(t=t, quat=quat, omega=z, u=z, length=np.zeros(quat.shape[:-1] + (6,)),
                      tension=np.zeros(quat.shape[:-1] + (6,)))
    st = straightness(traj)
    assert st[0] < 1e-9
    # the corner (0.2, 0) is 0.2 / sqrt(2) from the diagonal of length 0.2 sqrt(2): 0.5
    assert st[1] == pytest.approx(0.5, rel=1e-3)


def test_motor_pairing_finds_reciprocal_pairs_in_synthetic_changes():
    """Motors A, B move oppositely (B = -A + noise), C with A, D independently."""
    from eyesim.analysis import motor_pairing

    rng = np.random.default_rng(0)
    a = rng.normal(size=500)
    du = np.column_stack([a, -a + 0.1 * rng.normal(size=500), 2 * a, rng.normal(size=500)])
    out = motor_pairing(du, ("A", "B", "C", "D"), (("A", "B"), ("C", "D")))
    expected = np.corrcoef(du, rowvar=False)
    np.testing.assert_allclose(out["r"], expected)
    assert out["pairs"]["A-B"] < -0.99 and abs(out["pairs"]["C-D"]) < 0.15
    assert out["strongest_partner"]["A"]["motor"] == "B"
    assert out["strongest_partner"]["C"]["motor"] == "B"
    assert out["n_saccades"] == 500
