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

**Common random numbers.** The draws depend only on ``noise_seed``, the copy and the time bin,
never on the batch: every saccade and every candidate of a CMA-ES generation sees the same
``K`` noise realisations, so candidates are compared on the same noise, one saccade costs the
same alone or in any batch, and the cost is a deterministic function of the action.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eyesim import metrics, rotations

#: the name of the cost (:data:`eyesim.reward.COSTS`)
NAME = "endpoint_variance"
#: noisy copies simulated per rollout call, at most (memory: the rollout stores every state)
MAX_ROWS = 512


@dataclass(frozen=True)
class MotorNoise:
    """The noise of the module doc; the reward keys are ``noise_<field>``."""

    signal_fraction: float = 0.075  # SD of the signal-dependent noise per unit |pulse|, 1
    constant_deg: float = 0.6  # SD of the constant noise on the pulse, deg
    bin_s: float = 0.005  # each draw is held this long (the noise's correlation time), s
    copies: int = 16  # K, noisy copies of each saccade
    seed: int = 0  # seed of the draws (common to every saccade)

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

    @classmethod
    def from_weights(cls, w) -> MotorNoise:
        """The noise of a :class:`eyesim.reward.RewardWeights` (its ``noise_*`` keys)."""
        return cls(signal_fraction=w.noise_signal_fraction, constant_deg=w.noise_constant_deg,
                   bin_s=w.noise_bin_s, copies=w.noise_copies, seed=w.noise_seed)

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
