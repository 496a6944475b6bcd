"""Pulse-step generator (paper eqs. 2-6) against numerical integration and differentiation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from eyesim import pulse as ps

# (u0, B, D, k): fast/slow pulses, k below and above B, rising and falling commands (deg, 1/s)
CASES = [
    (0.0, 120.0, 10.0, 17.7),
    (-5.0, 100.0, 12.0, 5.0),
    (8.0, 40.0, -20.0, 25.0),
    (3.0, 1.0, -30.0, 25.0),
    (-2.0, 20.0, 4.0, 20.0),
]


def eq3_pulse(t, u0, B, D, k):
    """The pulse of eq. 3 with A from eq. 5, written out here independently."""
    A = (D - u0) * B**3 / (2.0 * k)
    return A * t**2 * np.exp(-B * t)


@pytest.mark.parametrize("u0,B,D,k", CASES)
def test_pulse_matches_eq3(u0, B, D, k):
    t = np.linspace(0.0, 8.0 / B, 50)
    np.testing.assert_allclose(ps.pulse(t, u0, B, D, k), eq3_pulse(t, u0, B, D, k), rtol=1e-12)


@pytest.mark.parametrize("u0,B,D,k", CASES)
def test_pulse_step_equals_integrated_eq2(u0, B, D, k):
    """u = p + k int p + u0 with int p integrated by an adaptive ODE solver."""
    t = np.linspace(0.0, 10.0 / B, 200)
    sol = solve_ivp(
        lambda s, y: [eq3_pulse(s, u0, B, D, k)],
        (0.0, t[-1]),
        [0.0],
        t_eval=t,
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
    )
    u_num = eq3_pulse(t, u0, B, D, k) + k * sol.y[0] + u0
    np.testing.assert_allclose(ps.pulse_step(t, u0, B, D, k), u_num, rtol=0, atol=1e-6)


@pytest.mark.parametrize("u0,B,D,k", CASES)
def test_pulse_step_starts_at_u0_and_tends_to_D(u0, B, D, k):
    assert ps.pulse_step(0.0, u0, B, D, k) == pytest.approx(u0, abs=1e-12)
    assert ps.pulse_step(80.0 / B, u0, B, D, k) == pytest.approx(D, abs=1e-9)


@pytest.mark.parametrize("u0,B,D,k", CASES)
def test_velocity_equals_numerical_derivative(u0, B, D, k):
    t = np.linspace(0.01 / B, 10.0 / B, 100)
    h = 1e-4 / B
    du = (ps.pulse_step(t + h, u0, B, D, k) - ps.pulse_step(t - h, u0, B, D, k)) / (2 * h)
    vel = ps.pulse_step_velocity(t, u0, B, D, k)
    np.testing.assert_allclose(vel, du, rtol=0, atol=1e-6 * np.abs(vel).max())
    assert ps.pulse_step_velocity(0.0, u0, B, D, k) == 0.0


@pytest.mark.parametrize("u0,B,D,k", CASES)
@pytest.mark.parametrize("t_end_scaled", [0.05, 1.0, 3.0, 40.0])
def test_energy_equals_quadrature_finite(u0, B, D, k, t_end_scaled):
    t_end = t_end_scaled / B
    num, err = quad(
        lambda s: ps.pulse_step_velocity(s, u0, B, D, k) ** 2, 0.0, t_end, epsabs=0, epsrel=1e-12
    )
    assert ps.pulse_step_energy(u0, B, D, k, t_end) == pytest.approx(num, rel=1e-9)


@pytest.mark.parametrize("u0,B,D,k", CASES)
def test_energy_equals_quadrature_infinite(u0, B, D, k):
    def f(s):
        return ps.pulse_step_velocity(s, u0, B, D, k) ** 2

    knee = 50.0 / B
    head, _ = quad(f, 0.0, knee, epsabs=0, epsrel=1e-12, limit=200)
    tail, _ = quad(f, knee, np.inf, epsabs=0, epsrel=1e-10)
    assert ps.pulse_step_energy(u0, B, D, k) == pytest.approx(head + tail, rel=1e-9)
    assert ps.pulse_step_energy(u0, B, D, k, np.inf) == ps.pulse_step_energy(u0, B, D, k)


def test_energy_zero_for_no_movement_and_grows_with_time():
    assert ps.pulse_step_energy(3.0, 100.0, 3.0, 10.0) == 0.0
    e = ps.pulse_step_energy(0.0, 100.0, 10.0, 10.0, np.array([0.0, 0.01, 0.05, 0.2, np.inf]))
    assert e[0] == 0.0
    assert np.all(np.diff(e) > 0)


def _params(rng, shape):
    u0 = rng.uniform(-0.3, 0.3, shape)
    B = rng.uniform(1.0, 150.0, shape)
    D = rng.uniform(-0.5, 0.5, shape)
    k = rng.uniform(1.0, 25.0, shape)
    return u0, B, D, k


@pytest.mark.parametrize("fn", [ps.pulse, ps.pulse_step, ps.pulse_step_velocity])
def test_broadcast_layout_time_before_motor(fn):
    rng = np.random.default_rng(0)
    u0, B, D, k = _params(rng, (2, 4, 3))
    t = np.linspace(0.0, 0.3, 7)
    out = fn(t, u0, B, D, k)
    assert out.shape == (2, 4, 7, 3)
    for i, j, m in np.ndindex(2, 4, 3):
        ref = fn(t, u0[i, j, m], B[i, j, m], D[i, j, m], k[i, j, m])
        assert ref.shape == (7,)
        np.testing.assert_allclose(out[i, j, :, m], ref, rtol=1e-14, atol=0)
    # scalar time -> the parameters' shape; parameters broadcast among themselves
    assert fn(0.1, u0, B, D, k).shape == (2, 4, 3)
    np.testing.assert_allclose(fn(t[2], u0, B, D, k), out[..., 2, :], rtol=1e-14, atol=0)
    assert fn(t, 0.0, B[0, 0], 0.2, 5.0).shape == (7, 3)
    assert np.ndim(fn(0.1, 0.0, 100.0, 0.2, 5.0)) == 0


def test_energy_broadcasting_per_saccade_duration():
    rng = np.random.default_rng(1)
    u0, B, D, k = _params(rng, (5, 3))
    t_end = rng.uniform(0.05, 0.5, (5, 1))
    e = ps.pulse_step_energy(u0, B, D, k, t_end)
    assert e.shape == (5, 3)
    for i, m in np.ndindex(5, 3):
        ref = ps.pulse_step_energy(u0[i, m], B[i, m], D[i, m], k[i, m], t_end[i, 0])
        assert e[i, m] == pytest.approx(float(ref), rel=1e-14)
