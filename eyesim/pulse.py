"""Pulse-step motor commands (paper eqs. 2-6).

Each motor ``m`` gets a pulse ``p(t) = A t^2 exp(-B t)`` (eq. 3) that is passed
directly and through an integrator of gain ``k`` (eq. 2)::

    u(t) = p(t) + k int_0^t p(x) dx + u0,

and the agent sets ``(B, D, k)`` with ``D = u(inf)`` instead of ``A`` (eqs. 5-6).

Units: ``u0``, ``D`` and every returned angle are in the caller's angle unit (rad or
deg; velocities in that unit per second, energies in that unit squared per second);
time ``t`` in s (``t >= 0``, time since saccade onset); ``B`` and ``k`` in 1/s, both > 0.

Shapes: the parameters ``u0, B, D, k`` broadcast together to ``(..., M)`` (a batch of
saccades by motors). With a time array ``t`` of shape ``(T,)`` the time functions return
``(..., T, M)``: time before the motor axis, as in ``Trajectory.u`` ``(N, T+1, 3)``.
With all parameters scalar they return ``t``'s shape; with a scalar ``t`` they return
the parameters' shape ``(..., M)``.

Other shapes (``env.pulse``, :data:`PULSE_SHAPES`): gamma pulses ``A t^n exp(-n B t / 2)``
of order 3, 4, 6 and 8, with the same peak time ``2/B`` and a faster decay (the paper's open
problem, Sec. VI-A), each with its closed-form command, velocity and energy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.special import gammainc


def pulse_amplitude(u0, B, D, k) -> np.ndarray:
    """Pulse amplitude ``A = (D - u0) B^3 / (2 k)`` that makes ``u(inf) = D`` (eq. 5)."""
    u0, B, D, k = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (u0, B, D, k)))
    return (D - u0) * B**3 / (2.0 * k)


def _time_and_params(t, *params):
    """Broadcast parameters to ``(..., M)`` and place time as ``(..., T, M)`` (module doc)."""
    params = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in params))
    t = np.asarray(t, dtype=float)
    if params[0].ndim == 0 or t.ndim == 0:
        return (t, *params)
    t_axes = t.ndim
    # parameters (..., M) -> (..., 1 x t.ndim, M); time (T,) -> (T, 1)
    params = [np.expand_dims(p, tuple(range(-1 - t_axes, -1))) for p in params]
    return (t[..., None], *params)


def pulse(t, u0, B, D, k) -> np.ndarray:
    """Pulse ``p(t) = A t^2 exp(-B t)`` (eq. 3) with ``A`` from eq. 5 (see module doc)."""
    t, u0, B, D, k = _time_and_params(t, u0, B, D, k)
    return pulse_amplitude(u0, B, D, k) * t**2 * np.exp(-B * t)


def pulse_step(t, u0, B, D, k) -> np.ndarray:
    """Motor command ``u(t)`` of eq. 4, the closed form of eq. 2 with the pulse of eq. 3.

    ``u(t) = u0 + 2 (A/B)(k/B^2)(1 - e^{-Bt}) - 2 (A/B)((k/B) t + ((k - B)/2) t^2) e^{-Bt}``;
    with eq. 5 substituted this is
    ``u0 + (D - u0) [1 - e^{-Bt} (1 + B t + (B^2/2)(1 - B/k) t^2)]``, so ``u(0) = u0`` and
    ``u(inf) = D``. Shapes and units: module doc.
    """
    t, u0, B, D, k = _time_and_params(t, u0, B, D, k)
    bt = np.asarray(B * t)  # an array also for scalars (0-d), so that it can be written in
    quad = bt * bt  # place below: the operations of the formula, in its order
    quad *= 0.5
    quad *= 1.0 - B / k
    shape = 1.0 + bt
    shape += quad
    np.negative(bt, out=bt)
    decay = np.exp(bt, out=bt)
    decay *= shape
    np.subtract(1.0, decay, out=decay)
    decay *= D - u0
    decay += u0
    return decay if decay.ndim else decay[()]  # scalars in, a scalar out


def pulse_step_velocity(t, u0, B, D, k) -> np.ndarray:
    """Motor velocity ``du/dt = p'(t) + k p(t) = A (2 t + (k - B) t^2) e^{-Bt}`` (eqs. 2-5).

    Shapes and units (angle unit per second): module doc.
    """
    t, u0, B, D, k = _time_and_params(t, u0, B, D, k)
    return pulse_amplitude(u0, B, D, k) * (2.0 * t + (k - B) * t**2) * np.exp(-B * t)


def _moment(n: int, B: np.ndarray, t_end: np.ndarray) -> np.ndarray:
    """``int_0^T t^n e^{-2Bt} dt = n!/(2B)^{n+1} (1 - e^{-2BT} sum_{j<=n} (2BT)^j/j!)``.

    The bracket is the regularised lower incomplete gamma function ``P(n+1, 2BT)``, which
    is exact for ``T = inf`` and free of cancellation for small ``BT``.
    """
    return math.factorial(n) / (2.0 * B) ** (n + 1) * gammainc(n + 1, 2.0 * B * t_end)


def pulse_step_energy(u0, B, D, k, t_end=np.inf) -> np.ndarray:
    """Integrated squared motor velocity ``int_0^t_end (du/dt)^2 dt`` of one motor (eq. 9).

    With ``du/dt = A (2t + c t^2) e^{-Bt}``, ``c = k - B``, the integral is
    ``A^2 (4 I_2 + 4 c I_3 + c^2 I_4)``, ``I_n = int_0^t_end t^n e^{-2Bt} dt`` (closed form,
    also for ``t_end = inf``). ``t_end`` (s) broadcasts against the parameters: pass shape
    ``(..., 1)`` for one duration per saccade. Returns the parameters' shape ``(..., M)``
    in (angle unit)^2 / s; summing over motors is the caller's.
    """
    u0, B, D, k, t_end = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (u0, B, D, k, t_end))
    )
    A = pulse_amplitude(u0, B, D, k)
    c = k - B
    return A**2 * (
        4.0 * _moment(2, B, t_end) + 4.0 * c * _moment(3, B, t_end) + c**2 * _moment(4, B, t_end)
    )


# ---------------------------------------------------------------------------------------
# Gamma pulses of higher order: the same peak time, a faster decay (paper Sec. VI-A)
# ---------------------------------------------------------------------------------------
#
# ``p_n(t) = A t^n e^{-b t}`` with ``b = n B / 2``: for every order ``n`` the pulse peaks at
# ``t = n / b = 2 / B``, where eq. 3's (n = 2) does, so ``B`` keeps its meaning and its range,
# but the tail decays ``n / 2`` times faster. With ``I(t) = int_0^t p_n = A n! / b^{n+1}
# P(n+1, b t)`` (``P`` the regularised lower incomplete gamma function), eq. 2 gives
#
#     u(t) = u0 + p_n(t) + k I(t),   u(inf) = u0 + k A n! / b^{n+1} = D
#     =>  A = (D - u0) b^{n+1} / (k n!)                                       (eq. 5 for n)
#     u(t) = u0 + (D - u0) [P(n+1, b t) + b^{n+1} t^n e^{-b t} / (k n!)]
#     du/dt = A e^{-b t} (n t^{n-1} + (k - b) t^n)
#
# n = 2 reproduces eqs. 3-5 exactly (up to rounding); the "paper" shape below still uses the
# functions above, bit for bit.


def _rate(B, order: int):
    return 0.5 * order * B


def gamma_pulse_amplitude(u0, B, D, k, order: int) -> np.ndarray:
    """``A = (D - u0) b^{n+1} / (k n!)``, ``b = n B / 2``: ``u(inf) = D`` (eq. 5 for order n)."""
    u0, B, D, k = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (u0, B, D, k)))
    b = _rate(B, order)
    return (D - u0) * b ** (order + 1) / (k * math.factorial(order))


def gamma_pulse(t, u0, B, D, k, order: int) -> np.ndarray:
    """Pulse ``p_n(t) = A t^n exp(-n B t / 2)`` (eq. 3 for ``order = 2``); see above."""
    t, u0, B, D, k = _time_and_params(t, u0, B, D, k)
    return gamma_pulse_amplitude(u0, B, D, k, order) * t**order * np.exp(-_rate(B, order) * t)


def gamma_pulse_step(t, u0, B, D, k, order: int) -> np.ndarray:
    """Motor command ``u(t) = u0 + (D - u0) [P(n+1, bt) + b^{n+1} t^n e^{-bt} / (k n!)]``.

    The closed form of eq. 2 with the order-``n`` pulse; ``u(0) = u0``, ``u(inf) = D``.
    """
    t, u0, B, D, k = _time_and_params(t, u0, B, D, k)
    b = _rate(B, order)
    bt = b * t
    direct = b * bt**order * np.exp(-bt) / (k * math.factorial(order))
    return u0 + (D - u0) * (gammainc(order + 1, bt) + direct)


def gamma_pulse_step_velocity(t, u0, B, D, k, order: int) -> np.ndarray:
    """Motor velocity ``du/dt = A e^{-bt} (n t^{n-1} + (k - b) t^n)`` (eq. 2, order n)."""
    t, u0, B, D, k = _time_and_params(t, u0, B, D, k)
    b = _rate(B, order)
    A = gamma_pulse_amplitude(u0, B, D, k, order)
    return A * np.exp(-b * t) * (order * t ** (order - 1) + (k - b) * t**order)


def gamma_pulse_step_energy(u0, B, D, k, order: int, t_end=np.inf) -> np.ndarray:
    """``int_0^t_end (du/dt)^2 dt = A^2 (n^2 J_{2n-2} + 2 n c J_{2n-1} + c^2 J_{2n})``.

    ``c = k - b``, ``J_m = int_0^t_end t^m e^{-2bt} dt`` in closed form (:func:`_moment` with
    rate ``b``), also for ``t_end = inf``; shapes and units as :func:`pulse_step_energy`.
    """
    u0, B, D, k, t_end = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (u0, B, D, k, t_end))
    )
    b = _rate(B, order)
    A = gamma_pulse_amplitude(u0, B, D, k, order)
    c = k - b
    n = order
    return A**2 * (n * n * _moment(2 * n - 2, b, t_end) + 2.0 * n * c * _moment(2 * n - 1, b, t_end)
                   + c * c * _moment(2 * n, b, t_end))


@dataclass(frozen=True)
class PulseShape:
    """One pulse shape's closed forms, each with the signature of the eq. 3 functions."""

    name: str
    order: int
    pulse: Callable
    command: Callable
    velocity: Callable
    energy: Callable  # (u0, B, D, k, t_end=inf)


def _gamma_shape(name: str, order: int) -> PulseShape:
    return PulseShape(
        name, order,
        pulse=lambda t, u0, B, D, k: gamma_pulse(t, u0, B, D, k, order),
        command=lambda t, u0, B, D, k: gamma_pulse_step(t, u0, B, D, k, order),
        velocity=lambda t, u0, B, D, k: gamma_pulse_step_velocity(t, u0, B, D, k, order),
        energy=lambda u0, B, D, k, t_end=np.inf: gamma_pulse_step_energy(u0, B, D, k, order,
                                                                         t_end),
    )


#: ``env.pulse`` choices: the paper's ``A t^2 e^{-Bt}`` (eqs. 3-5, the default) and gamma
#: pulses of order 3, 4, 6 and 8 with the same peak time 2/B and a 1.5x / 2x / 3x / 4x faster
#: decay (the higher the order, the narrower the burst about its peak).
PULSE_SHAPES: dict[str, PulseShape] = {
    "paper": PulseShape("paper", 2, pulse, pulse_step, pulse_step_velocity, pulse_step_energy),
    "gamma3": _gamma_shape("gamma3", 3),
    "gamma4": _gamma_shape("gamma4", 4),
    "gamma6": _gamma_shape("gamma6", 6),
    "gamma8": _gamma_shape("gamma8", 8),
}


def get_shape(name: str) -> PulseShape:
    """The :class:`PulseShape` called ``name``; ValueError naming the choices otherwise."""
    if not isinstance(name, str) or name not in PULSE_SHAPES:
        raise ValueError(f"pulse must be one of {sorted(PULSE_SHAPES)}, got {name!r}")
    return PULSE_SHAPES[name]
