"""Saccade metrics on synthetic traces with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from eyesim import metrics, rotations
from eyesim.trajectory import Trajectory

DT = 1e-3


def _line_trace(x, v0, n):
    """Orientation trace v(t) = v0 + x(t) n (x: (..., T)) -> (..., T, 3)."""
    return np.asarray(v0) + np.asarray(x)[..., None] * np.asarray(n)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def test_displacement_is_distance_from_start():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(4, 10, 3))
    a = metrics.displacement(v)
    assert a.shape == (4, 10)
    for i, j in np.ndindex(4, 10):
        assert a[i, j] == pytest.approx(np.sqrt(np.sum((v[i, j] - v[i, 0]) ** 2)))
    np.testing.assert_allclose(metrics.amplitude(v), a[:, -1])


@pytest.mark.parametrize("tau", [0.013, 0.04, 0.1])
def test_settling_time_exponential_approach(tau):
    t = np.arange(0.0, 2.0 + DT / 2, DT)
    amp = 12.0
    v = _line_trace(amp * (1 - np.exp(-t / tau)), [0.5, -3.0, 7.0], _unit([0.2, 1.0, -0.7]))
    # exact time at which |a - a_f| = 0.05 a_f for a_f = amp (1 - e^{-t_end/tau})
    e_end = np.exp(-t[-1] / tau)
    t_star = -tau * np.log(0.05 * (1 - e_end) + e_end)
    assert t_star == pytest.approx(tau * np.log(20), rel=1e-6)
    ts = metrics.settling_time(t, v)
    assert t_star <= ts < t_star + DT
    # a wider band settles earlier: |a - a_f| = 0.1 a_f
    assert metrics.settling_time(t, v, band=0.1) == pytest.approx(tau * np.log(10), abs=DT)


def test_settling_time_uses_last_exit_and_batches():
    t = np.arange(0.0, 1.0 + DT / 2, DT)
    x = np.ones((3, t.size))
    x[:, :50] = np.linspace(0.0, 1.0, 50)  # ramp into the band
    x[1, 700] = 1.2  # a late excursion outside the band (above)
    x[2, 400] = 0.9  # (below)
    v = _line_trace(x, [0.0, 1.0, 2.0], _unit([0.0, 1.0, 1.0]))
    ts = metrics.settling_time(t, v)
    assert ts.shape == (3,)
    # ramp x = i/49: samples 0..46 are below 0.95 (46/49 = 0.939), 47 is the first inside
    np.testing.assert_allclose(ts, [t[47], t[701], t[401]])
    # no movement at all -> 0
    assert metrics.settling_time(t, np.zeros((t.size, 3))) == 0.0


def test_overshoot_of_underdamped_step():
    """x = 1 - e^{-s t}(cos w t + (s/w) sin w t) peaks at t = pi/w at 1 + e^{-s pi / w}."""
    s, w = 30.0, 80.0
    t = np.arange(0.0, 1.5 + DT / 2, DT)
    x = 1 - np.exp(-s * t) * (np.cos(w * t) + s / w * np.sin(w * t))
    t_fine = np.linspace(0.0, 1.5, 2_000_001)
    x_max_fine = 1 - np.exp(-s * t_fine) * (np.cos(w * t_fine) + s / w * np.sin(w * t_fine))
    assert x_max_fine.max() == pytest.approx(1 + np.exp(-s * np.pi / w), rel=1e-10)
    v = _line_trace(20.0 * x, [1.0, 2.0, -1.0], _unit([0.1, -0.6, 0.8]))
    expected = np.exp(-s * np.pi / w)  # final value 1 to within e^{-45}
    # the sampled maximum lies within a sample of the peak (relative error ~ (w dt)^2)
    assert metrics.overshoot(v) == pytest.approx(expected, rel=2e-2)
    assert metrics.overshoot_pct(v) == pytest.approx(100 * expected, rel=2e-2)


def test_overshoot_constructed_and_none():
    t = np.arange(0.0, 0.5 + DT / 2, DT)
    x = np.minimum(t / 0.1, 1.0)
    x_over = x + 0.25 * np.exp(-(((t - 0.15) / 0.02) ** 2))  # peak 1.25 at t = 0.15
    v = _line_trace(np.stack([x, x_over, 3.0 * x]), [0.0, 0.0, 0.0], _unit([0, 1, 0]))
    np.testing.assert_allclose(metrics.overshoot(v), [0.0, 0.25, 0.0], atol=1e-12)
    np.testing.assert_allclose(metrics.overshoot_pct(v)[1], 25.0)
    assert metrics.overshoot(np.zeros((5, 3))) == 0.0


def test_accuracy_error_ignores_torsion():
    v_final = np.array([[9.0, 4.0, -2.0], [-3.0, 1.0, 1.0]])
    goal = np.array([[1.0, 1.0], [1.0, 1.0]])
    # (3, -3) -> sqrt(18); (0, 0) -> 0 whatever the torsion
    np.testing.assert_allclose(metrics.accuracy_error(v_final, goal), [np.sqrt(18.0), 0.0])
    goal3 = np.array([[100.0, 1.0, 1.0], [-7.0, 1.0, 1.0]])
    np.testing.assert_allclose(metrics.accuracy_error(v_final, goal3), [np.sqrt(18.0), 0.0])


def _constant_rate_rotation(axis, rate, q0, t):
    """Rotation at a constant head-fixed angular velocity ``rate * axis``: q(t) = e(t) q0."""
    return rotations.quat_mul(rotations.axis_angle_quat(axis, rate * t), q0)


@pytest.mark.parametrize("axis", [[0, 0, 1], [0, 1, 0], [0, 0.6, -0.8]])
def test_peak_and_track_velocity_of_constant_rotation(axis):
    """A rotation about an axis in Listing's plane from primary moves the gaze at the rate."""
    rate = 7.0  # rad/s
    t = np.arange(0.0, 0.1 + DT / 2, DT)
    q = _constant_rate_rotation(np.asarray(axis, float), rate, np.array([1.0, 0, 0, 0]), t)
    omega = np.broadcast_to(rate * np.asarray(axis, float), (t.size, 3))
    assert metrics.peak_velocity(omega) == pytest.approx(rate)
    speed = metrics.track_velocity(t, q)
    assert speed.shape == t.shape
    np.testing.assert_allclose(speed, rate, rtol=1e-4)
    assert metrics.peak_track_velocity(t, q[None]) == pytest.approx([rate], rel=1e-4)


def test_track_velocity_ignores_torsion():
    """Torsion about the line of sight at primary leaves the gaze direction still."""
    t = np.arange(0.0, 0.1 + DT / 2, DT)
    q = _constant_rate_rotation(np.array([1.0, 0, 0]), 5.0, np.array([1.0, 0, 0, 0]), t)
    np.testing.assert_allclose(metrics.track_velocity(t, q), 0.0, atol=1e-12)


def test_track_velocity_off_listing_axis():
    """Gaze speed is rate * |n x g| for a fixed axis n: here n at 60 deg to the gaze."""
    rate = 4.0
    n = np.array([0.5, np.sqrt(3) / 2, 0.0])
    t = np.arange(0.0, 0.2 + DT / 2, DT)
    q = _constant_rate_rotation(n, rate, np.array([1.0, 0, 0, 0]), t)
    np.testing.assert_allclose(metrics.track_velocity(t, q), rate * np.sqrt(3) / 2, rtol=1e-4)


def test_angular_velocity_from_er_constant_rotation():
    """Constant head-fixed omega from an eccentric, torted start: r's axis changes in time."""
    rate = 6.0
    axis = _unit([0.3, -0.5, 0.8])
    q0 = rotations.rotvec_to_quat(np.array([0.05, 0.3, -0.4]))
    t = np.arange(0.0, 0.15 + DT / 2, DT)
    q = _constant_rate_rotation(axis, rate, q0, t)
    r = rotations.quat_to_er(q)
    # the direction of r turns (by ~50 deg), so the r x dr/dt term matters
    assert np.linalg.norm(np.cross(_unit(r[0]), _unit(r[-1]))) > 0.5
    w = metrics.angular_velocity_from_er(t, r[None])
    assert w.shape == (1, t.size, 3)
    np.testing.assert_allclose(w[0], np.broadcast_to(rate * axis, w[0].shape), atol=1e-4 * rate)


def test_torsion_transient_and_final():
    t = np.arange(0.0, 0.2 + DT / 2, DT)
    s = t / t[-1]
    vx = np.stack([0.3 - 1.5 * 4 * s * (1 - s), -0.2 + 0.8 * s])
    v = np.zeros((2, t.size, 3))
    v[..., 0] = vx
    v[..., 1] = 10 * s  # non-torsional motion does not count
    np.testing.assert_allclose(metrics.torsion_during(v), [1.5, 0.8], rtol=1e-12)
    np.testing.assert_allclose(metrics.torsion_final(v), [0.3, 0.6], atol=1e-12)
    # from the midpoint (s = 0.5) on: the bump rises back by 1.5, the ramp adds 0.4
    mid = t.size // 2
    np.testing.assert_allclose(metrics.torsion_during(v, start_idx=mid), [1.5, 0.4], rtol=1e-9)


def test_saccade_metrics_on_synthetic_trajectory():
    """Exponential approach along a fixed Listing axis, angle theta(t) = Th (1 - e^{-t/tau})."""
    tau, dt = 0.02, 1e-3
    t = np.arange(0.0, 0.8 + dt / 2, dt)
    thetas = np.radians([10.0, 25.0])
    phis = np.radians([30.0, -120.0])  # axis direction in the (y, z) plane
    axes = np.stack([np.zeros(2), np.sin(phis), np.cos(phis)], axis=-1)
    theta = thetas[:, None] * (1 - np.exp(-t / tau))
    theta_dot = thetas[:, None] / tau * np.exp(-t / tau)
    quat = np.stack([rotations.axis_angle_quat(axes[i], theta[i]) for i in range(2)])
    omega = theta_dot[..., None] * axes[:, None, :]
    n_t = t.size
    traj = Trajectory(
        t=t,
        quat=quat,
        omega=omega,
        u=np.zeros((2, n_t, 3)),
        length=np.zeros((2, n_t, 6)),
        tension=np.zeros((2, n_t, 6)),
    )
    final_deg = np.degrees(thetas * (1 - np.exp(-t[-1] / tau)))
    goal_deg = final_deg[:, None] * axes[:, 1:] + np.array([[0.3, -0.4], [0.0, 0.0]])
    m = metrics.saccade_metrics(traj, goal_deg)
    for value in m.values():
        assert value.shape == (2,)
    np.testing.assert_allclose(m["amplitude_deg"], final_deg, rtol=1e-9)
    assert np.all(m["settling_time_s"] >= tau * np.log(20) - 1e-9)
    assert np.all(m["settling_time_s"] < tau * np.log(20) + dt)
    np.testing.assert_allclose(m["overshoot_pct"], 0.0, atol=1e-9)
    np.testing.assert_allclose(m["accuracy_error_deg"], [0.5, 0.0], atol=1e-9)
    peak = np.degrees(thetas / tau)
    np.testing.assert_allclose(m["peak_velocity_deg_s"], peak, rtol=1e-12)
    # second-order one-sided difference at t = 0: error ~ (dt / tau)^2 / 3
    np.testing.assert_allclose(m["peak_track_velocity_deg_s"], peak, rtol=2e-3)
    np.testing.assert_allclose(m["torsion_transient_deg"], 0.0, atol=1e-9)
    np.testing.assert_allclose(m["torsion_final_deg"], 0.0, atol=1e-9)


def test_nonfinite_trace_gives_nan():
    t = np.arange(0.0, 0.01 + DT / 2, DT)
    v = np.ones((t.size, 3)) * t[:, None]
    v[-1] = np.nan
    assert np.isnan(metrics.settling_time(t, v))
    assert np.isnan(metrics.overshoot(v))


def test_track_velocity_from_omega_matches_finite_differences_on_a_simulated_saccade():
    """|omega x g| equals the finite-difference speed of the line of sight (oblique saccade)."""
    from eyesim.rollout import BatchRollout

    br = BatchRollout(nthread=1)
    steps = 400
    u = np.zeros((1, steps + 1, 3))
    u[0, :, :] = np.radians([8.0, 4.0, -2.0])  # horizontal, vertical and torsional components
    traj = br.simulate(u, np.array([[1.0, 0.0, 0.0, 0.0]]))
    analytic = metrics.track_velocity_from_omega(traj.quat, traj.omega)[0]
    numeric = metrics.track_velocity(traj.t, traj.quat)[0]
    # away from the onset, where the speed jumps within a step
    np.testing.assert_allclose(analytic[20:], numeric[20:], rtol=2e-2, atol=1e-3)
    assert analytic.max() > 1.0  # a real movement (rad/s)
    # torsion alone does not move the line of sight
    pure_torsion = np.tile([0.0, 0.0, 0.0], (1, 5, 1))
    pure_torsion[..., 0] = 3.0
    q = np.tile([1.0, 0.0, 0.0, 0.0], (1, 5, 1))
    assert np.allclose(metrics.track_velocity_from_omega(q, pure_torsion), 0.0)
