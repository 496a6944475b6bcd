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


def assert_velocity_is_derivative(command, velocity, u0, B, D, k, n_points):
    """``velocity`` equals the central difference of ``command`` over 0.01/B-10/B, and is 0 at
    t = 0."""
    t = np.linspace(0.01 / B, 10.0 / B, n_points)
    h = 1e-4 / B
    du = (command(t + h, u0, B, D, k) - command(t - h, u0, B, D, k)) / (2 * h)
    vel = velocity(t, u0, B, D, k)
    np.testing.assert_allclose(vel, du, rtol=0, atol=1e-6 * np.abs(vel).max())
    assert velocity(0.0, u0, B, D, k) == 0.0


@pytest.mark.parametrize("u0,B,D,k", CASES)
def test_velocity_equals_numerical_derivative(u0, B, D, k):
    assert_velocity_is_derivative(ps.pulse_step, ps.pulse_step_velocity, u0, B, D, k, 100)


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


# ----------------------------------------------------------------- the other pulse shapes
SHAPES = [name for name in ps.PULSE_SHAPES if name != "paper"]


def gamma_definition(t, u0, B, D, k, order):
    """p_n(t) = A t^n exp(-n B t / 2), A = (D - u0) b^(n+1) / (k n!), written out here."""
    b = 0.5 * order * B
    A = (D - u0) * b ** (order + 1) / (k * np.prod(np.arange(1, order + 1)))
    return A * t**order * np.exp(-b * t)


def test_paper_shape_is_eq3_functions_unchanged():
    shape = ps.get_shape("paper")
    assert shape.command is ps.pulse_step and shape.energy is ps.pulse_step_energy
    assert shape.pulse is ps.pulse and shape.velocity is ps.pulse_step_velocity


@pytest.mark.parametrize("u0,B,D,k", CASES)
def test_gamma2_reproduces_eq3(u0, B, D, k):
    t = np.linspace(0.0, 10.0 / B, 60)
    np.testing.assert_allclose(ps.gamma_pulse_step(t, u0, B, D, k, 2),
                               ps.pulse_step(t, u0, B, D, k), rtol=0, atol=1e-10)
    assert ps.gamma_pulse_step_energy(u0, B, D, k, 2, 3.0 / B) == pytest.approx(
        float(ps.pulse_step_energy(u0, B, D, k, 3.0 / B)), rel=1e-10)


@pytest.mark.parametrize("name", SHAPES)
@pytest.mark.parametrize("u0,B,D,k", CASES)
def test_shape_command_equals_integrated_eq2(name, u0, B, D, k):
    """u = p + k int p + u0, int p by an adaptive ODE solver on the definition of p."""
    order = ps.get_shape(name).order
    t = np.linspace(0.0, 10.0 / B, 150)
    sol = solve_ivp(lambda s, y: [gamma_definition(s, u0, B, D, k, order)], (0.0, t[-1]), [0.0],
                    t_eval=t, method="DOP853", rtol=1e-12, atol=1e-14)
    u_num = gamma_definition(t, u0, B, D, k, order) + k * sol.y[0] + u0
    shape = ps.get_shape(name)
    np.testing.assert_allclose(shape.command(t, u0, B, D, k), u_num, rtol=0, atol=1e-6)
    np.testing.assert_allclose(shape.pulse(t, u0, B, D, k),
                               gamma_definition(t, u0, B, D, k, order), rtol=1e-12, atol=1e-300)
    assert shape.command(0.0, u0, B, D, k) == pytest.approx(u0, abs=1e-12)
    assert shape.command(80.0 / B, u0, B, D, k) == pytest.approx(D, abs=1e-9)


@pytest.mark.parametrize("name", SHAPES)
@pytest.mark.parametrize("u0,B,D,k", CASES)
def test_shape_velocity_and_energy(name, u0, B, D, k):
    shape = ps.get_shape(name)
    assert_velocity_is_derivative(shape.command, shape.velocity, u0, B, D, k, 80)
    for t_end in (0.05 / B, 1.0 / B, 40.0 / B):
        num, _ = quad(lambda s: shape.velocity(s, u0, B, D, k) ** 2, 0.0, t_end,
                      epsabs=0, epsrel=1e-12, limit=200)
        assert shape.energy(u0, B, D, k, t_end) == pytest.approx(num, rel=1e-8)
    full, _ = quad(lambda s: shape.velocity(s, u0, B, D, k) ** 2, 0.0, np.inf, epsabs=0,
                   epsrel=1e-10, limit=400)
    assert shape.energy(u0, B, D, k) == pytest.approx(full, rel=1e-7)


@pytest.mark.parametrize("name", SHAPES)
def test_shape_peaks_at_2_over_B_and_decays_faster(name):
    B, t = 50.0, np.linspace(0.0, 0.5, 50001)
    p = ps.get_shape(name).pulse(t, 0.0, B, 10.0, 5.0)
    assert t[np.argmax(p)] == pytest.approx(2.0 / B, abs=2e-5)
    paper = ps.pulse(t, 0.0, B, 10.0, 5.0)
    late = t > 6.0 / B  # the tail, relative to each pulse's peak
    assert np.all(p[late] / p.max() < paper[late] / paper.max())


def test_shape_shapes_broadcast():
    shape = ps.get_shape("gamma4")
    u = shape.command(np.linspace(0, 0.2, 11), np.zeros((4, 3)), 80.0, 10.0, 5.0)
    assert u.shape == (4, 11, 3)
    assert shape.energy(np.zeros((4, 3)), 80.0, 10.0, 5.0, np.full((4, 1), 0.1)).shape == (4, 3)


@pytest.mark.parametrize("bad", ["gamma5", "", None, 2])
def test_unknown_shape_is_named(bad):
    with pytest.raises(ValueError, match="pulse must be one of"):
        ps.get_shape(bad)
