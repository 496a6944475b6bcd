"""Motor noise on the pulse-step command and the endpoint variance it causes.

The cost ``endpoint_variance`` (registered in :mod:`eyesim.reward`) charges what a saccade's
commands would do if they were noisy, the principle of Harris & Wolpert (1998, Nature 394:
780-784: noise whose SD grows with the signal) that van Beers (2008, PLoS ONE 3: e2070) showed
to predict the main sequence when signal-dependent noise (favouring slow saccades) meets
constant noise (favouring short ones).

**Which signal.** The noise is added where the burst is: to the pulse ``p(t)`` of eq. 3, and
it takes the pulse's path of eq. 2, directly to the motor and through the integrator of gain
``k``::

    eta(t)  = g(t) [ s |p(t)| xi_s(t) + c xi_c(t) ],     g(t) = 1 for t < t_d, else 0
    u~(t)   = u(t) + eta(t) + k int_0^t eta(x) dx                                (eq. 2)

``s`` (``noise_signal_fraction``, 1) is the SD per unit pulse and ``c``
(``noise_constant_deg``, deg) the constant SD; ``xi`` are standard normal draws held for
``noise_bin_s`` (the noise's correlation time). The pulse, not the command ``u``: the pulse is
the part of the command whose size grows with the saccade's speed (its peak is
``(D - u0) 2 B e^-2 / k``), so noise proportional to it gives the speed cost of Harris &
Wolpert, while noise proportional to ``u`` would charge the held eccentric position, the same
for every way of getting there. The gate ``g``: the burst is on only during the saccade (eq.
10's ``t_d`` of the noise-free saccade, settling or movement duration as the reward's), so the
constant noise that the integrator accumulates grows with the duration, van Beers' cost of
slow saccades. The integrated part of the noise persists as an error of the held position;
the direct part has died out by the end of the horizon.

**Which cost.** The variance of the final gaze (yaw, pitch of the final rotation vector, as
eq. 8, deg^2: the trace of its covariance) about the mean of the ``K`` noisy copies (``ddof
= 1``, unbiased). Not the squared error about the goal: its bias part is eq. 8's already;
``E[|x - goal|^2] = |mean - goal|^2 + variance``, so ``lambda_a (pi/180)^2`` on this cost
makes the pair eq. 8's expectation under the noise.

**Three estimators** (``noise_method``). "mc": the sample variance of ``K`` noisy copies, K
simulations a saccade, relative SD about ``sqrt(2/(K-1))``. "linear" (the default): the
integrated offset of each motor is Gaussian with a variance known in closed form
(:func:`final_offset_variance`), and the plant turns it into gaze through its gain, measured
by one simulation per motor (:func:`linear_variance`): M simulations a saccade, no sampling
error, within a few percent of K = 256 copies where measured (docs/noise.md). "static": the
same closed-form variance through the plant's *static* gain at the final command, from M + 1
static equilibria (:func:`static_variance`, no simulation): right where the eye has settled
by the end of the horizon, as the fit's 1.6 s saccades have.

**Common random numbers.** The draws depend only on ``noise_seed``, the copy and the time bin,
never on the batch: every saccade and every candidate of a CMA-ES generation sees the same
``K`` noise realisations, so candidates are compared on the same noise, one saccade costs the
same alone or in any batch, and the cost is a deterministic function of the action.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from eyesim import metrics, rotations

#: the name of the cost (:data:`eyesim.reward.COSTS`)
NAME = "endpoint_variance"
#: the same variance relative to the squared intended amplitude (``eyesim.reward``)
RELATIVE_NAME = "relative_endpoint_variance"
#: the two noise sources of the module doc, each of which its own costs can weigh
SOURCES = ("signal", "constant")
#: the costs of one source alone (``<cost>_<source>``, e.g. ``relative_endpoint_variance_
#: constant``): the variance the noise causes with the other source's level at 0
SOURCE_COSTS = {f"{cost}_{src}": (cost, src) for cost in (NAME, RELATIVE_NAME)
                for src in SOURCES}
#: the costs that need the noisy copies simulated
COSTS = (NAME, RELATIVE_NAME, *SOURCE_COSTS)
#: the smallest amplitude the relative cost divides by (deg): a saccade to where the eye is
#: already has no scale of its own
MIN_AMPLITUDE_DEG = 1.0
#: noisy copies simulated per rollout call, at most (memory: the rollout stores every state)
MAX_ROWS = 512
#: the estimators of the variance (``noise_method``)
METHODS = ("linear", "static", "mc")


@dataclass(frozen=True)
class MotorNoise:
    """The noise of the module doc; the reward keys are ``noise_<field>``."""

    signal_fraction: float = 0.075  # SD of the signal-dependent noise per unit |pulse|, 1
    constant_deg: float = 0.6  # SD of the constant noise on the pulse, deg
    bin_s: float = 0.005  # each draw is held this long (the noise's correlation time), s
    copies: int = 16  # K, noisy copies of each saccade (method "mc")
    seed: int = 0  # seed of the draws (common to every saccade)
    #: "linear": :func:`linear_variance` (M simulations a saccade, deterministic); "static":
    #: :func:`static_variance` (M + 1 static equilibria, no simulation); "mc": the sample
    #: variance of K noisy copies (:func:`noisy_endpoints`, K simulations a saccade)
    method: str = "linear"

    def __post_init__(self) -> None:
        for name in ("signal_fraction", "constant_deg", "bin_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) \
                    or not np.isfinite(v) or v < 0:
                raise ValueError(f"reward noise_{name} must be a finite number >= 0, got {v!r}")
        if not self.bin_s > 0:
            raise ValueError(f"reward noise_bin_s must be > 0 s, got {self.bin_s!r}")
        for name, low in (("copies", 2), ("seed", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) \
                    or not float(v).is_integer() or v < low:
                raise ValueError(f"reward noise_{name} must be an integer >= {low}, got {v!r}")
            object.__setattr__(self, name, int(v))
        if self.method not in METHODS:
            raise ValueError(f"reward noise_method must be one of {list(METHODS)}, got "
                             f"{self.method!r}")

    @classmethod
    def from_weights(cls, w) -> MotorNoise:
        """The noise of a :class:`eyesim.reward.RewardWeights` (its ``noise_*`` keys)."""
        return cls(signal_fraction=w.noise_signal_fraction, constant_deg=w.noise_constant_deg,
                   bin_s=w.noise_bin_s, copies=w.noise_copies, seed=w.noise_seed,
                   method=w.noise_method)

    def draws(self, t: np.ndarray, n_motors: int) -> tuple[np.ndarray, np.ndarray]:
        """Standard normal ``xi_s, xi_c``, each (K, len(t), M), held over bins of ``bin_s``."""
        t = np.asarray(t, dtype=float)
        bins = np.floor(t / self.bin_s + 1e-9).astype(int)
        rng = np.random.default_rng(self.seed)
        xi = rng.standard_normal((2, self.copies, int(bins[-1]) + 1, n_motors))
        return xi[0][:, bins], xi[1][:, bins]


def command_noise(t, p_deg, k, t_gate, noise: MotorNoise) -> np.ndarray:
    """The noise of the command ``eta + k int eta`` (module doc), (N, K, T+1, M) deg.

    ``t`` (T+1,) s on a uniform grid; ``p_deg`` the pulse (N, T+1, M) deg; ``k`` (N, M) 1/s;
    ``t_gate`` (N,) s, the end of the burst. The integral is the left Riemann sum on ``t``.
    """
    t = np.asarray(t, dtype=float)
    xi_s, xi_c = noise.draws(t, p_deg.shape[-1])
    gate = (t[None, :] < np.asarray(t_gate, dtype=float)[:, None])[:, None, :, None]
    eta = noise.signal_fraction * np.abs(p_deg)[:, None] * xi_s + noise.constant_deg * xi_c
    eta = np.where(gate, eta, 0.0)  # (N, K, T+1, M)
    dt = t[1] - t[0]
    integral = np.zeros_like(eta)
    np.cumsum(eta[:, :, :-1], axis=2, out=integral[:, :, 1:])
    integral *= dt * np.asarray(k, dtype=float)[:, None, None, :]
    return eta + integral


def burst_end(traj, duration: str = "settling", threshold_deg_s: float = 30.0) -> np.ndarray:
    """The end of each saccade's burst, (N,) s: eq. 10's ``t_d`` of the noise-free saccade
    (95 % settling time, or the movement offset for ``duration="movement"``); the whole
    horizon where it is undefined (a diverged saccade), 0 where nothing moved."""
    if duration == "movement":
        onset, offset = metrics.movement_times(
            traj.t, np.degrees(metrics.speed(traj.omega)), threshold_deg_s)
        t_end = np.where(np.isnan(onset), 0.0, offset)
    else:
        t_end = metrics.settling_time(traj.t, rotations.quat_to_rotvec(traj.quat))
    return np.where(np.isfinite(t_end), t_end, traj.t[-1])


def noisy_endpoints(task, traj, params, quat0, omega0, u0_deg,
                    noise: MotorNoise | None = None) -> np.ndarray:
    """The final gaze (yaw, pitch) deg of ``K`` noisy copies of each saccade, (N, K, 2).

    ``task`` is the :class:`eyesim.env.SaccadeTask` that simulated ``traj`` (the noise-free
    batch) from ``quat0, omega0, u0_deg`` with ``params`` (B, D deg, k; (N, M)). The N K copies
    run through the task's batched rollout, ``MAX_ROWS`` copies per call.
    """
    w = task.config.weights
    noise = noise or MotorNoise.from_weights(w)
    B, D, k = params["B"], params["D"], params["k"]
    u0_deg = np.asarray(u0_deg, dtype=float)
    quat0, omega0 = np.asarray(quat0, dtype=float), np.asarray(omega0, dtype=float)
    t_gate = burst_end(traj, w.duration, w.duration_threshold_deg_s)
    n, n_k = len(B), noise.copies
    out = np.empty((n, n_k, 2))
    step = max(1, MAX_ROWS // n_k)
    for a in range(0, n, step):  # chunks of whole saccades, each one batched rollout
        rows = slice(a, min(a + step, n))
        p = task.pulses(u0_deg[rows], B[rows], D[rows], k[rows])
        du = command_noise(task.t, p, k[rows], t_gate[rows], noise)
        u = traj.u[rows][:, None] + np.radians(du)
        m = u.shape[0]
        sim = task.rollout.simulate(u.reshape(m * n_k, *u.shape[2:]),
                                    np.repeat(quat0[rows], n_k, axis=0),
                                    np.repeat(omega0[rows], n_k, axis=0))
        end = rotations.quat_to_rotvec(sim.quat[:, -1])[:, 1:3]
        out[rows] = np.degrees(end).reshape(m, n_k, 2)
    return out


def endpoint_variance(endpoints_deg: np.ndarray) -> np.ndarray:
    """Trace of the sample covariance (ddof 1) of the final gaze over the copies, (N,) deg^2
    (``endpoints_deg`` (N, K, 2))."""
    x = np.asarray(endpoints_deg, dtype=float)
    return np.sum(np.var(x, axis=1, ddof=1), axis=-1)


def final_offset_variance(t, p_deg, k, t_gate, noise: MotorNoise):
    """Variance (N, M) deg^2 of each motor's final offset ``k int_0^T eta`` (module doc) in
    closed form, and the mean time (N,) s at which it accumulates (weighted by its share).

    The draws are independent per bin, so the variance is ``k^2 dt^2 sum_b [s^2 (sum_{j in b}
    g_j |p_j|)^2 + c^2 (sum_{j in b} g_j)^2]`` over the left Riemann sum's samples j < T.
    """
    t = np.asarray(t, dtype=float)
    dt = t[1] - t[0]
    bins = np.floor(t[:-1] / noise.bin_s + 1e-9).astype(int)
    g = (t[None, :-1] < np.asarray(t_gate, dtype=float)[:, None]).astype(float)  # (N, T)
    starts = np.flatnonzero(np.diff(bins, prepend=-1))  # first sample of each bin
    sp = np.add.reduceat(g[..., None] * np.abs(p_deg[:, :-1]), starts, axis=1)  # (N, bins, M)
    sg = np.add.reduceat(g, starts, axis=1)
    per_bin = noise.signal_fraction ** 2 * sp ** 2 + noise.constant_deg ** 2 * sg[..., None] ** 2
    per_bin *= (np.asarray(k, dtype=float) * dt)[:, None, :] ** 2  # (N, bins, M)
    var = per_bin.sum(axis=1)
    share = per_bin.sum(axis=2)  # (N, bins)
    t_bin = (np.arange(share.shape[1]) + 0.5) * noise.bin_s
    total = share.sum(axis=1)
    t_mean = np.where(total > 0, share @ t_bin / np.where(total > 0, total, 1.0),
                      np.asarray(t_gate, dtype=float))
    return var, np.minimum(t_mean, t_gate)


def _final_offsets(task, traj, params, u0_deg, noise: MotorNoise | None):
    """:func:`final_offset_variance` of the batch ``traj`` that ``task`` simulated: each motor's
    final offset variance (N, M) deg^2 and the mean time (N,) s it accumulates, under
    ``noise`` (None: the task's reward keys)."""
    w = task.config.weights
    noise = noise or MotorNoise.from_weights(w)
    B, D, k = params["B"], params["D"], params["k"]
    t_gate = burst_end(traj, w.duration, w.duration_threshold_deg_s)
    p = task.pulses(np.asarray(u0_deg, dtype=float), B, D, k)
    return final_offset_variance(task.t, p, k, t_gate, noise)


def linear_variance(task, traj, params, quat0, omega0, u0_deg, noise: MotorNoise | None = None,
                    delta_deg: float = 0.5) -> np.ndarray:
    """A linearised estimate of :func:`endpoint_variance` (N,) deg^2 from M simulations a
    saccade instead of K: the final gaze's sensitivity G_m (2,) to a step of ``delta_deg`` on
    motor m (from the mean time the offset accumulates), times the closed-form variance of
    that motor's final offset (:func:`final_offset_variance`), ``sum_m |G_m|^2 var_m``. It
    neglects the noise's direct, transient part and the plant's nonlinearity over the noise's
    range."""
    var_m, t_on = _final_offsets(task, traj, params, u0_deg, noise)
    n, m = var_m.shape
    step = np.radians(delta_deg) * (task.t[None, :] >= t_on[:, None])  # (N, T+1)
    u = np.repeat(traj.u[:, None], m, axis=1)  # (N, M copies, T+1, M motors)
    u[:, np.arange(m), :, np.arange(m)] += step[None]
    sim = task.rollout.simulate(u.reshape(n * m, *u.shape[2:]),
                                np.repeat(np.asarray(quat0, float), m, axis=0),
                                np.repeat(np.asarray(omega0, float), m, axis=0))
    end = np.degrees(rotations.quat_to_rotvec(sim.quat[:, -1])[:, 1:3]).reshape(n, m, 2)
    base = np.degrees(rotations.quat_to_rotvec(traj.quat[:, -1])[:, 1:3])
    gain = (end - base[:, None]) / delta_deg  # (N, M, 2) deg of gaze per deg of motor
    return np.sum(np.sum(gain ** 2, axis=-1) * var_m, axis=-1)


def static_variance(task, traj, params, quat0, omega0, u0_deg, noise: MotorNoise | None = None,
                    delta_deg: float = 0.5) -> np.ndarray:
    """:func:`linear_variance` with the plant's static gain instead of a simulated one, (N,)
    deg^2: the final offsets (:func:`final_offset_variance`) are held motor angles, so where the
    eye has come to rest by the end of the horizon their effect on the final gaze is the
    change of the static equilibrium (:meth:`eyesim.rollout.BatchRollout.rest_quat`) at the
    final command ``u(T)`` for a step of ``delta_deg`` on each motor: M + 1 solves a saccade
    instead of M simulations. It also neglects an offset's unfinished settling (its share
    ``exp(-(T - t) / tau)`` of the plant's time constant tau) and falls back to
    :func:`linear_variance` for a saccade whose equilibria the solver does not find."""
    var_m, _ = _final_offsets(task, traj, params, u0_deg, noise)
    n, m = var_m.shape
    u = np.repeat(np.asarray(traj.u[:, -1], dtype=float)[:, None], m + 1, axis=1)  # (N, M+1, M)
    u[:, 1 + np.arange(m), np.arange(m)] += np.radians(delta_deg)
    quat, ok = task.rollout.rest_quat(u.reshape(n * (m + 1), m))
    gaze = np.degrees(rotations.quat_to_rotvec(quat)[:, 1:3]).reshape(n, m + 1, 2)
    gain = (gaze[:, 1:] - gaze[:, :1]) / delta_deg  # (N, M, 2) deg of gaze per deg of motor
    var = np.sum(np.sum(gain ** 2, axis=-1) * var_m, axis=-1)
    bad = ~ok.reshape(n, m + 1).all(axis=1)
    if bad.any():
        sub = {key: v[bad] for key, v in params.items()}
        var[bad] = linear_variance(task, traj[bad], sub, np.asarray(quat0)[bad],
                                   np.asarray(omega0)[bad], np.asarray(u0_deg)[bad], noise,
                                   delta_deg)
    return var


def source_noise(noise: MotorNoise, source: str) -> MotorNoise:
    """``noise`` with only ``source`` (:data:`SOURCES`) left: the other level set to 0, the
    draws unchanged. The sources are independent, so their variances add up to the whole
    noise's: exactly for "static", and for "linear" to within the effect on the gain of the
    time its step is taken at (the mean time the offset accumulates, which depends on the
    mix; 5e-4 relative where tested). Each part is its level squared times a function of the
    saccade alone, so weights on the two parts fit both levels at once: a weight ``w`` on the
    ``s``-part is the level ``s sqrt(w)`` at weight 1."""
    if source not in SOURCES:
        raise ValueError(f"noise source must be one of {list(SOURCES)}, got {source!r}")
    return replace(noise, **{"constant_deg" if source == "signal" else "signal_fraction": 0.0})


def saccade_variance(task, traj, params, quat0, omega0, u0_deg,
                     noise: MotorNoise | None = None) -> np.ndarray:
    """The ``endpoint_variance`` cost (N,) deg^2 of the batch ``traj`` that ``task`` simulated
    (arguments as :func:`noisy_endpoints`), by the noise's ``method``."""
    noise = noise or MotorNoise.from_weights(task.config.weights)
    if noise.method == "linear":
        return linear_variance(task, traj, params, quat0, omega0, u0_deg, noise)
    if noise.method == "static":
        return static_variance(task, traj, params, quat0, omega0, u0_deg, noise)
    return endpoint_variance(noisy_endpoints(task, traj, params, quat0, omega0, u0_deg, noise))
