"""The five costs of the paper (eqs. 8-12) and their weighted sum, the reward (eq. 7).

Units (docs/reference/plant.md; the reference code's, which give the paper's weights their balance):

========== ===================================================== ============
cost       definition                                            unit
========== ===================================================== ============
accuracy   (r_y^D - r_y^f)^2 + (r_z^D - r_z^f)^2, eq. 8           rad^2
energy     int_0^t_d sum_m (du_m/dt)^2 dt, eq. 9                  deg^2 / s
duration   1 - 1 / (1 + beta t_d), eq. 10, t_d = 95% settling     1
           (or, ``duration="movement"``, the speed-threshold duration)
force      sum_m (T_m,a - T_m,b)^2 at the final orientation, 11   N^2
overshoot  |r|^max / |r|^f - 1 (eye displacement), eq. 12         1
========== ===================================================== ============

Beside them (``RewardWeights.extra``): ``endpoint_variance``, the variance (deg^2) of the final
gaze when the commands carry motor noise (:mod:`eyesim.noise`, keys ``noise_*``), and
``relative_endpoint_variance``, that variance over the squared intended amplitude; and each of
them for one noise source alone (``endpoint_variance_signal``, ``..._constant``,
``relative_endpoint_variance_signal``, ``..._constant``), whose two weights fit the noise's two
levels (:func:`eyesim.noise.source_noise`).

``r`` here is the rotation vector (axis * angle) of the eye, ``r^f`` its final sample.
The reward is ``R = -sum_i lambda_i C_i`` (eq. 7 with R_i = -C_i).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from eyesim import metrics, noise, pulse, rotations
from eyesim.trajectory import Trajectory

#: The paper's five costs (eq. 7), in the order of :meth:`RewardWeights.as_array`.
COST_NAMES = ("accuracy", "energy", "duration", "force", "overshoot")
#: eye3's antagonist pairs (indices into its strings MR LR SO IR SR IO): one pair per motor.
#: Other plants' pairs come from their description (:class:`eyesim.plant.PlantDescription`).
EYE3_ANTAGONISTS: tuple[tuple[int, int], ...] = ((0, 1), (2, 3), (4, 5))
#: ``reward.duration`` choices: the paper's 95 % settling time (eq. 10's t_d, the default) or
#: the movement-based duration, offset - onset of the eye speed against a threshold
#: (:func:`eyesim.metrics.movement_times`); with "movement" the energy of eq. 9 is integrated
#: from 0 to the movement offset.
DURATIONS = ("settling", "movement")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of eq. 7 (paper's values by default) with the unit each multiplies."""

    lambda_a: float = 100.0  # accuracy, per rad^2
    lambda_e: float = 1e-6  # energy, per deg^2/s
    lambda_d: float = 1.0  # duration, dimensionless
    lambda_f: float = 2.0  # force, per N^2
    lambda_o: float = 1.0  # overshoot, dimensionless
    beta: float = 0.6  # temporal discount rate of eq. 10, 1/s
    duration: str = "settling"  # t_d of eqs. 9-10: "settling" (95 %) or "movement"
    duration_threshold_deg_s: float = 30.0  # speed threshold of the movement duration, deg/s
    #: further registered costs (:data:`COSTS`) and their weights, e.g. {"cocontraction": 0.1}
    extra: Mapping[str, float] = field(default_factory=dict)
    #: the motor noise of the ``endpoint_variance`` cost (:class:`eyesim.noise.MotorNoise`;
    #: read only when that cost is among the terms)
    noise_signal_fraction: float = noise.MotorNoise.signal_fraction  # SD per unit |pulse|, 1
    noise_constant_deg: float = noise.MotorNoise.constant_deg  # constant SD on the pulse, deg
    noise_bin_s: float = noise.MotorNoise.bin_s  # correlation time of the noise draws, s
    noise_copies: int = noise.MotorNoise.copies  # K, noisy copies per saccade
    noise_seed: int = noise.MotorNoise.seed  # seed of the draws, common to every saccade
    noise_method: str = noise.MotorNoise.method  # "linear" (M simulations), "static" (M + 1
    # equilibria, no simulation) or "mc" (K copies)

    def __post_init__(self) -> None:
        if not isinstance(self.duration, str) or self.duration not in DURATIONS:
            raise ValueError(f"reward duration must be one of {list(DURATIONS)}, "
                             f"got {self.duration!r}")
        extra = dict(self.extra or {})
        object.__setattr__(self, "extra", extra)
        for name, value in extra.items():
            if name not in COSTS or name in COST_NAMES:
                raise ValueError(f"reward extra cost {name!r} is not a registered cost other "
                                 f"than the paper's five; registered: {sorted(COSTS)}")
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
                    or not np.isfinite(value) or value < 0:
                raise ValueError(f"reward extra weight {name} must be finite and >= 0, "
                                 f"got {value}")
        for name, value in asdict(self).items():
            if name in ("duration", "extra", "noise_method"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
                    or not np.isfinite(value) or value < 0:
                raise ValueError(f"reward weight {name} must be finite and >= 0, got {value}")
        noise.MotorNoise.from_weights(self)  # ValueError naming the noise_* key
        if not self.duration_threshold_deg_s > 0:
            raise ValueError("reward weight duration_threshold_deg_s must be > 0, got "
                             f"{self.duration_threshold_deg_s}")

    def as_array(self) -> np.ndarray:
        """Weights in the order of :data:`COST_NAMES`."""
        return np.array([self.lambda_a, self.lambda_e, self.lambda_d, self.lambda_f,
                         self.lambda_o])


def accuracy_cost(rotvec_final: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Eq. 8: squared yaw/pitch error (rad^2) of the final rotation vector; torsion excluded.

    ``rotvec_final`` (..., 3) rad; ``goal`` (..., 2) = (r_y^D, r_z^D) rad.
    """
    d = np.asarray(rotvec_final)[..., 1:3] - np.asarray(goal)
    return np.sum(d * d, axis=-1)


def energy_cost(u0_deg, B, D_deg, k, t_d, shape: str = "paper") -> np.ndarray:
    """Eq. 9: integral to the settling time ``t_d`` of the summed squared motor velocities.

    Closed form of the pulse-step command (eq. 4; another ``shape`` of
    :data:`eyesim.pulse.PULSE_SHAPES`: its own closed form); motors on the last axis of the
    parameters, angles in degrees, so the result is in deg^2/s.
    """
    t_end = np.asarray(t_d, dtype=float)[..., None]
    energy = pulse.pulse_step_energy if shape == "paper" else pulse.get_shape(shape).energy
    return np.sum(energy(u0_deg, B, D_deg, k, t_end=t_end), axis=-1)


def duration_cost(t_d, beta: float = 0.6) -> np.ndarray:
    """Eq. 10: hyperbolic discount of the duration ``t_d`` (s; 95% settling time in the paper),
    ``beta`` in 1/s."""
    t_d = np.asarray(t_d, dtype=float)
    return 1.0 - 1.0 / (1.0 + beta * t_d)


def force_cost(tension_final: np.ndarray,
               antagonists: tuple[tuple[int, int], ...] = EYE3_ANTAGONISTS) -> np.ndarray:
    """Eq. 11: sum over the motors of (T_a - T_b)^2 of each motor's antagonist strings, N^2
    (``antagonists``: string index pairs; 0 for a plant without built-in pairs)."""
    tension_final = np.asarray(tension_final)
    if not antagonists:
        return np.zeros(tension_final.shape[:-1])
    return sum(
        (tension_final[..., a] - tension_final[..., b]) ** 2 for a, b in antagonists
    )


def cocontraction_cost(tension_final: np.ndarray) -> np.ndarray:
    """Summed squared final tensions, N^2: a force cost that presupposes no pairing of the
    strings (for plants without built-in antagonists, e.g. one cable per motor)."""
    tension_final = np.asarray(tension_final)
    return np.sum(tension_final * tension_final, axis=-1)


def overshoot_cost(rotvec: np.ndarray) -> np.ndarray:
    """Eq. 12: max vectorial displacement over the final one, minus 1 (0 if none)."""
    return metrics.overshoot(rotvec)


@dataclass
class SaccadeContext:
    """What a cost may read about a batch of N simulated saccades (units as in the module
    table): the trajectory, the goal (N, 2) rad, the pulse-step parameters (N, M) in the
    motor order, the durations ``t_d`` and the energy integral's end ``t_energy`` (s), the
    saccade metrics (:func:`eyesim.metrics.saccade_metrics`, may be empty), the pulse shape,
    the plant description (None: eye3's antagonists) and eq. 10's beta (1/s)."""

    trajectory: Trajectory
    goal: np.ndarray
    u0_deg: np.ndarray
    B: np.ndarray
    D_deg: np.ndarray
    k: np.ndarray
    t_d: np.ndarray
    t_energy: np.ndarray
    metrics: Mapping[str, np.ndarray] = field(default_factory=dict)
    shape: str = "paper"
    plant: object | None = None
    beta: float = 0.6
    overshoot: np.ndarray | None = None  # eq. 12 (fraction) when the caller has it already
    primary_tension: np.ndarray | None = None  # (S,) N, the strings at the primary equilibrium
    energy_scale: float = 1.0  # factor on eq. 9 (a plant's motor degree in eye3's units)
    force_scale: float = 1.0  # factor on eq. 11 (a plant's holding tensions in eye3's units)
    #: the variance (N,) deg^2 of the final gaze under motor noise, ``endpoint_variance``
    #: (:func:`eyesim.noise.saccade_variance`; None: not simulated)
    endpoint_variance: np.ndarray | None = None
    #: the same variance caused by each noise source alone, by source name
    #: (:data:`eyesim.noise.SOURCES`; None: not simulated)
    source_variance: Mapping[str, np.ndarray] | None = None


#: Every cost by name: a function of a :class:`SaccadeContext` returning (N,). A new cost is
#: one function decorated with :func:`register_cost` and one entry in the reward config.
COSTS: dict[str, Callable[[SaccadeContext], np.ndarray]] = {}


def register_cost(name: str):
    """Decorator: register ``fn(ctx) -> (N,)`` as the cost ``name``."""
    def add(fn):
        if name in COSTS:
            raise ValueError(f"cost {name!r} is registered already")
        COSTS[name] = fn
        return fn
    return add


@register_cost("accuracy")
def _accuracy(ctx: SaccadeContext) -> np.ndarray:
    return accuracy_cost(ctx.trajectory.rotvec[:, -1], ctx.goal)


@register_cost("energy")
def _energy(ctx: SaccadeContext) -> np.ndarray:
    e = energy_cost(ctx.u0_deg, ctx.B, ctx.D_deg, ctx.k, ctx.t_energy, ctx.shape)
    return e if ctx.energy_scale == 1.0 else ctx.energy_scale * e


@register_cost("duration")
def _duration(ctx: SaccadeContext) -> np.ndarray:
    return duration_cost(ctx.t_d, ctx.beta)


@register_cost("force")
def _force(ctx: SaccadeContext) -> np.ndarray:
    """Eq. 11 on the plant's antagonist pairs; a plant without built-in pairs (each motor one
    cable, e.g. eye6) has :func:`tension_change_cost` as its force term instead."""
    pairs = EYE3_ANTAGONISTS if ctx.plant is None else ctx.plant.antagonists
    if not pairs and ctx.primary_tension is not None:
        f = tension_change_cost(ctx.trajectory.tension_final, ctx.primary_tension)
    else:
        f = force_cost(ctx.trajectory.tension_final, pairs)
    return f if ctx.force_scale == 1.0 else ctx.force_scale * f


@register_cost("overshoot")
def _overshoot(ctx: SaccadeContext) -> np.ndarray:
    if ctx.overshoot is not None:
        return np.asarray(ctx.overshoot)
    return overshoot_cost(ctx.trajectory.rotvec)


@register_cost("cocontraction")
def _cocontraction(ctx: SaccadeContext) -> np.ndarray:
    return cocontraction_cost(ctx.trajectory.tension_final)


@register_cost(noise.NAME)
def _endpoint_variance(ctx: SaccadeContext) -> np.ndarray:
    """Variance of the final gaze under motor noise, deg^2 (:mod:`eyesim.noise`)."""
    if ctx.endpoint_variance is None:
        raise ValueError(f"the {noise.NAME} cost needs the noisy copies of each saccade, which "
                         "SaccadeTask simulates when the reward has that term")
    return np.asarray(ctx.endpoint_variance)


def relative_variance_cost(variance_deg2, rotvec_start: np.ndarray, goal: np.ndarray,
                           min_amplitude_deg: float = noise.MIN_AMPLITUDE_DEG) -> np.ndarray:
    """The endpoint variance (deg^2) over the squared intended amplitude (start gaze to goal,
    deg, at least ``min_amplitude_deg``): the squared coefficient of variation of the
    endpoint, 1. Human endpoint scatter grows in proportion to the amplitude (van Opstal &
    van Gisbergen 1989, Vision Res 29: 1183-1196), so a tolerance for it does too: the same
    SD costs a small saccade more than a large one, where ``endpoint_variance`` charges both
    alike (Harris & Wolpert's 1998 fixed tolerance). ``rotvec_start`` (N, 3) rad, ``goal``
    (N, 2) rad."""
    a = np.degrees(np.linalg.norm(np.asarray(goal) - np.asarray(rotvec_start)[..., 1:3],
                                  axis=-1))
    return np.asarray(variance_deg2) / np.maximum(a, min_amplitude_deg) ** 2


@register_cost(noise.RELATIVE_NAME)
def _relative_endpoint_variance(ctx: SaccadeContext) -> np.ndarray:
    """:func:`relative_variance_cost` of the noisy copies' endpoint variance."""
    start = rotations.quat_to_rotvec(ctx.trajectory.quat[:, 0])
    return relative_variance_cost(_endpoint_variance(ctx), start, ctx.goal)


def _source_cost(cost: str, source: str):
    def fn(ctx: SaccadeContext) -> np.ndarray:
        if ctx.source_variance is None or source not in ctx.source_variance:
            raise ValueError(f"the {cost}_{source} cost needs the variance of the {source} "
                             "noise alone, which SaccadeTask simulates when the reward has it")
        var = np.asarray(ctx.source_variance[source])
        if cost == noise.NAME:
            return var
        return relative_variance_cost(var, rotations.quat_to_rotvec(ctx.trajectory.quat[:, 0]),
                                      ctx.goal)
    fn.__doc__ = f"``{cost}`` of the {source} noise alone (:func:`eyesim.noise.source_noise`)."
    return fn


for _name, (_cost, _source) in noise.SOURCE_COSTS.items():
    register_cost(_name)(_source_cost(_cost, _source))


def tension_change_cost(tension_final: np.ndarray, tension_primary: np.ndarray) -> np.ndarray:
    """sum_i (T_i - T_i^primary)^2 at the final orientation, N^2: eq. 11's holding effort for a
    plant without built-in antagonist pairs. Like eq. 11 it is 0 at primary position and grows
    with the tension each string needs to hold the eye eccentric; it presupposes no pairing,
    and it charges co-contraction (all tensions up) as well as release (towards slack)."""
    d = np.asarray(tension_final) - np.asarray(tension_primary)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged saccade: inf, penalised
        return np.sum(d * d, axis=-1)


@register_cost("tension_change")
def _tension_change(ctx: SaccadeContext) -> np.ndarray:
    if ctx.primary_tension is None:
        raise ValueError("the tension_change cost needs the primary tensions (SaccadeTask)")
    return tension_change_cost(ctx.trajectory.tension_final, ctx.primary_tension)


@dataclass(frozen=True)
class Reward:
    """Eq. 7 as data: costs by name (:data:`COSTS`) and their weights, R = -sum w_i C_i.

    Every named cost is computed (the report reads all of them), zero weights included.
    """

    weights: Mapping[str, float]

    def __post_init__(self) -> None:
        unknown = sorted(set(self.weights) - set(COSTS))
        if unknown:
            raise ValueError(f"unknown cost(s) {unknown}; registered: {sorted(COSTS)}")

    @classmethod
    def from_weights(cls, w: RewardWeights) -> Reward:
        """The paper's five costs with ``lambda_*``, then ``w.extra`` in its order."""
        paper = dict(zip(COST_NAMES, (float(x) for x in w.as_array()), strict=True))
        return cls({**paper, **{k: float(v) for k, v in w.extra.items()}})

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.weights)

    def costs(self, ctx: SaccadeContext) -> dict[str, np.ndarray]:
        """Every cost (N,) of the batch described by ``ctx``."""
        return {name: np.asarray(COSTS[name](ctx)) for name in self.weights}

    def total(self, costs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Eq. 7: R = -(lambda_a C_acc + lambda_e C_en + lambda_d C_dur + lambda_f C_for
        + lambda_o C_over [+ the extra terms])."""
        return -sum(w * np.asarray(costs[name]) for name, w in self.weights.items())


def saccade_costs(
    traj: Trajectory, goal: np.ndarray, u0_deg, B, D_deg, k, beta: float = 0.6, t_d=None,
    overshoot=None, duration: str = "settling", t_energy=None, shape: str = "paper",
    threshold_deg_s: float = 30.0,
) -> dict[str, np.ndarray]:
    """All five costs (N,) of a batch of simulated saccades (see the module table for units).

    ``goal`` (N, 2) rad; pulse-step parameters (N, 3) per motor in the order of ``traj.u``;
    ``t_d`` the durations (s) of the chosen ``duration`` (:data:`DURATIONS`: 95% settling
    times, or movement durations offset - onset) and ``overshoot`` (fraction) when the caller
    has them already (from :func:`eyesim.metrics.saccade_metrics`); ``t_energy`` the end of
    eq. 9's integral (default ``t_d`` for settling, the movement offset for "movement").
    ``shape``: the pulse shape of the commands (:func:`eyesim.pulse.get_shape`).
    """
    rotvec = traj.rotvec
    if duration not in DURATIONS:
        raise ValueError(f"duration must be one of {list(DURATIONS)}, got {duration!r}")
    if duration == "movement" and (t_d is None or t_energy is None):
        spd = np.degrees(metrics.speed(traj.omega))
        onset, offset = metrics.movement_times(traj.t, spd, threshold_deg_s)
        if t_d is None:
            t_d = metrics.movement_duration(traj.t, spd, threshold_deg_s)
        if t_energy is None:
            t_energy = np.where(np.isnan(onset), 0.0, offset)
    if t_d is None:
        t_d = metrics.settling_time(traj.t, rotvec)
    if t_energy is None:
        t_energy = t_d
    ctx = SaccadeContext(trajectory=traj, goal=goal, u0_deg=u0_deg, B=B, D_deg=D_deg, k=k,
                         t_d=t_d, t_energy=t_energy, shape=shape, beta=beta,
                         overshoot=overshoot)
    return {name: np.asarray(COSTS[name](ctx)) for name in COST_NAMES}


def total_reward(costs: dict[str, np.ndarray], weights: RewardWeights) -> np.ndarray:
    """Eq. 7: R = -(lambda_a C_acc + lambda_e C_en + lambda_d C_dur + lambda_f C_for
    + lambda_o C_over)."""
    return Reward.from_weights(weights).total(costs)
