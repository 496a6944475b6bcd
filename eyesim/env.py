"""The saccade task as Gymnasium environments: one step is one whole open-loop saccade.

* **State** (eq. 1): ``s = (r_x^0, r_y^0, r_z^0, u_L^0, u_H^0, u_R^0, r_y^D, r_z^D)``: the start
  orientation (rotation vector, axis * angle), the start motor angles and the 2-D goal, all in
  degrees and divided by the scales of :class:`SaccadeConfig` so that they lie in about [-1, 1].
* **Action** (eq. 6): ``a = (B_L, D_L, k_L, B_H, D_H, k_H, B_R, D_R, k_R)`` in [-1, 1], mapped
  linearly to the bounds of docs/reference/plant.md (B in 1/s, D in deg, k in 1/s).
* **Step**: the pulse-step commands of eqs. 2-5 drive the plant for ``horizon_s`` (0.8 s by
  default: a matched pulse-step is within 0.03 deg of its 3 s final position after 0.8 s,
  docs/reference/plant.md), the reward is eq. 7, and the episode ends (``terminated=True``).
* **Chaining** (docs/reference/human.md): each saccade starts where the last ended
  (orientation, velocity and motors); the eye returns to primary position when it leaves
  +-40 deg or the simulation diverged. Goals: yaw and pitch uniform in +-40 deg, redrawn until
  3-60 deg from the start.

:class:`SaccadeEnv` is the single environment; :class:`SaccadeVectorEnv` steps ``num_envs``
saccades in one batched rollout. Both run the same :class:`SaccadeBatch` code, so sub-env
``i`` of a vector env seeded ``s`` equals a single env seeded ``s + i``. Their ``reset`` and
``step`` check what they are given (:func:`check_seed`, :func:`check_options`, actions of
exactly ``(9,)`` / ``(num_envs, 9)`` real numbers) and raise ``ValueError`` naming it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from eyesim import goals, metrics, noise, pulse, reward, rotations
from eyesim.plant import PlantDescription, load_model, model_file, plants
from eyesim.rollout import BatchRollout
from eyesim.trajectory import Trajectory

#: The scaled state lies in [-OBS_BOUND, OBS_BOUND] (it is about [-1, 1]; clipped for safety).
OBS_BOUND = 2.0
#: Mappings of the action box to (B, k): eq. 6's linear one, or log-uniform (same range).
ACTION_SCALES = ("linear", "log")


@dataclass
class SaccadeConfig:
    """Every number of the task a user may change, with its unit."""

    horizon_s: float = 0.8  # simulated time per saccade, s
    B_range: tuple[float, float] = (1.0, 150.0)  # pulse decay rate, 1/s
    D_range_deg: tuple[float, float] = (-30.0, 30.0)  # final motor angle, deg
    k_range: tuple[float, float] = (1.0, 25.0)  # integrator gain, 1/s
    goal_range_deg: float = 40.0  # goals' yaw and pitch uniform in +-this, deg
    min_amplitude_deg: float = 3.0  # goal at least this far from the start, deg
    max_amplitude_deg: float = 60.0  # and at most this far, deg
    reset_limit_deg: float = 40.0  # back to primary when |r_y| or |r_z| exceeds this, deg
    motor_reset_limit_deg: float = 45.0  # ... or when a motor ends beyond this angle, deg
    obs_scale_rot_deg: float = 40.0  # orientation scale of the state, deg
    obs_scale_motor_deg: float = 30.0  # motor-angle scale of the state, deg
    obs_scale_goal_deg: float = 40.0  # goal scale of the state, deg
    divergence_penalty: float = 100.0  # reward of a diverged saccade is minus this
    weights: reward.RewardWeights = field(default_factory=reward.RewardWeights)
    nthread: int | None = None  # rollout threads (None: one per core)
    plant: str = "eye3"  # the plant: models/<plant>/<plant>.xml (eyesim.plant.model_file)
    model_path: str | None = None  # another MJCF file (None: the plant's model)
    #: how an action in [-1, 1] maps to B and to k: "linear" (the paper's eq. 6) or "log"
    #: (log-uniform over the same range: equal resolution per factor; for k it puts the slow
    #: vertical plant's k ~ 3-4 1/s mid-range instead of 8 % from the edge). D is linear.
    B_scale: str = "linear"
    k_scale: str = "log"
    #: pulse shape of eq. 3 (:data:`eyesim.pulse.PULSE_SHAPES`): "paper" (A t^2 e^{-Bt}) or a
    #: gamma pulse "gamma3" / "gamma4" with the same peak time 2/B and a faster decay
    pulse: str = "paper"
    #: factor on the energy cost (eq. 9, motor deg^2/s): 1 for eye3; a plant whose motor
    #: degree moves its strings less sets (its string travel per degree / eye3's)^2
    energy_scale: float = 1.0
    #: factor on the force cost (eq. 11, N^2): 1 for eye3; a plant whose strings must change
    #: their tensions more to hold the same eccentric eye sets the ratio that brings its force
    #: cost back to eye3's size, so that lambda_f keeps the paper's balance
    force_scale: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.weights, dict):
            self.weights = reward.RewardWeights(**self.weights)
        for name in ("B_range", "D_range_deg", "k_range"):
            pair = getattr(self, name)
            ok = isinstance(pair, (tuple, list, np.ndarray)) and len(pair) == 2 \
                and all(_is_real(x) and math.isfinite(x) for x in pair)
            if not ok or not pair[0] < pair[1]:
                raise ValueError(f"{name} must be an increasing (low, high) pair of finite "
                                 f"numbers, got {pair!r}")
            setattr(self, name, (float(pair[0]), float(pair[1])))
        if self.B_range[0] <= 0 or self.k_range[0] <= 0:
            raise ValueError("B_range and k_range must be positive (1/s)")
        for name in ("B_scale", "k_scale"):
            if getattr(self, name) not in ACTION_SCALES:
                raise ValueError(f"{name} must be one of {ACTION_SCALES}, "
                                 f"got {getattr(self, name)!r}")
        pulse.get_shape(self.pulse)  # ValueError naming the choices
        for f in fields(self):  # every plain number: finite (NaN passes a '> 0' test)
            v = getattr(self, f.name)
            if isinstance(f.default, float) and not (_is_real(v) and math.isfinite(v)):
                raise ValueError(f"{f.name} must be a finite number, got {v!r}")
        for name in ("energy_scale", "force_scale"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.horizon_s <= 0:
            raise ValueError(f"horizon_s must be > 0, got {self.horizon_s}")
        if not 0 <= self.min_amplitude_deg < self.max_amplitude_deg:
            raise ValueError("need 0 <= min_amplitude_deg < max_amplitude_deg")
        for f in fields(self):
            if (f.name.startswith("obs_scale") or f.name.endswith("limit_deg")
                    or f.name == "goal_range_deg") and getattr(self, f.name) <= 0:
                raise ValueError(f"{f.name} must be > 0, got {getattr(self, f.name)}")
        if self.nthread is not None and (not isinstance(self.nthread, (int, np.integer))
                                         or isinstance(self.nthread, bool) or self.nthread < 1):
            raise ValueError(f"nthread must be null or an integer >= 1, got {self.nthread!r}")
        if self.model_path is not None and not isinstance(self.model_path, str):
            raise ValueError(f"model_path must be null or a file name, got {self.model_path!r}")
        if self.model_path is None:
            model_file(self.plant)  # ValueError naming the plants there are

    def check_model(self, description: PlantDescription | None = None) -> PlantDescription:
        """The model's plant description; ValueError when ``model_path`` is a model of another
        shipped plant (its motors, count and names, are that plant's and not ``plant``'s, whose
        ranges and scales this config holds). A model of motors no plant has (your own) passes:
        :meth:`matches_plant` tells. ``description``: the model's, if already read (else the
        file is loaded: :class:`~eyesim.plant.ModelLoadError` for a missing or unusable one)."""
        if description is None:
            description = PlantDescription.from_model(load_model(self.model_file),
                                                       source=self.model_file)
        if self.model_path is None or self.matches_plant(description):
            return description
        own = _motors(self.plant)
        for other in plants():
            if other != self.plant and _motors(other) == description.motor_names:
                raise ValueError(
                    f"model_path {self.model_path} has {description.n_motors} motors "
                    f"{list(description.motor_names)} (plant {other}'s), but plant "
                    f"{self.plant!r} ({model_file(self.plant)}) has {len(own)} {list(own)}: "
                    f"set plant={other} or give a model of plant {self.plant!r}")
        return description

    def matches_plant(self, description: PlantDescription) -> bool:
        """Whether the model described has the motors (count and names) of ``plant``'s model."""
        return description.motor_names == _motors(self.plant)

    @property
    def model_file(self) -> str:
        """The MJCF file of this task: ``model_path`` if given, else the plant's model."""
        return self.model_path if self.model_path is not None else str(model_file(self.plant))

    @classmethod
    def from_dict(cls, d: dict | None) -> SaccadeConfig:
        """Build from a plain mapping (e.g. a Hydra node); unknown keys are an error."""
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(
                f"unknown saccade-env config key(s): {unknown}; known: {sorted(known)}"
            )
        return cls(**d)


@dataclass
class SaccadeResult:
    """Everything one batched step produced (arrays over the batch)."""

    trajectory: Trajectory
    reward: np.ndarray
    costs: dict[str, np.ndarray]
    metrics: dict[str, np.ndarray]
    params: dict[str, np.ndarray]  # B (1/s), D (deg), k (1/s), (N, M) in the motor order
    goal_deg: np.ndarray
    n_clipped: np.ndarray
    diverged: np.ndarray


class SaccadeTask:
    """Action -> pulse-step commands -> batched simulation -> metrics and reward (no state)."""

    def __init__(self, config: SaccadeConfig | None = None, rollout: BatchRollout | None = None,
                 reward_fn: reward.Reward | None = None):
        self.config = config or SaccadeConfig()
        self.rollout = rollout or BatchRollout(
            model=self.config.model_file, nthread=self.config.nthread
        )
        #: the plant description (motors, strings, antagonists) read from the model
        self.plant = plant = self.rollout.description
        if rollout is None:
            self.config.check_model(plant)
        #: the reward of eq. 7: costs by name and their weights
        self.reward = reward_fn or reward.Reward.from_weights(self.config.weights)
        m = self.n_motors = plant.n_motors
        self.act_dim = 3 * m  # (B, D, k) per motor, eq. 6
        self.obs_dim = 3 + m + 2  # start orientation, start motors, goal, eq. 1
        self.primary_deg = np.degrees(plant.primary_u)
        #: index into the motor order of each motor of the state / action order
        self._act_to_motor = plant.action_index()
        #: string tensions (S,) N with the eye at primary and the motors at their primary angles
        self.primary_tension = self.rollout.plant.primary_tensions()
        self._motor_to_act = np.argsort(self._act_to_motor)
        self.dt = self.rollout.dt
        self.steps = int(round(self.config.horizon_s / self.dt))
        if self.steps < 2:
            raise ValueError(f"horizon_s must be at least two time steps ({2 * self.dt} s), got "
                             f"{self.config.horizon_s}")
        self.t = np.arange(self.steps + 1) * self.dt
        cfg = self.config
        lo = np.array([cfg.B_range[0], cfg.D_range_deg[0], cfg.k_range[0]])
        hi = np.array([cfg.B_range[1], cfg.D_range_deg[1], cfg.k_range[1]])
        self._lo = np.tile(lo, m)  # action layout (B, D, k) x motors in the action order
        self._hi = np.tile(hi, m)
        # columns mapped log-uniformly (B_scale, k_scale == "log"), in (B, D, k) x M layout
        self._log = np.tile([cfg.B_scale == "log", False, cfg.k_scale == "log"], m)

    # -------------------------------------------------------------- action
    def action_to_params(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Map eq. 6 actions (N, 3M) in [-1, 1] to (B, D_deg, k), each (N, M) in the motor order.

        D is the final motor angle: the plant's primary angle plus the mapped offset (eye3's
        primary angles are 0). Non-finite entries raise ``ValueError`` naming them; entries
        outside [-1, 1] are clipped and counted (second return value, per saccade).
        """
        action = np.asarray(action, dtype=float)
        if action.ndim != 2 or action.shape[1] != self.act_dim:
            raise ValueError(f"action must have shape (N, {self.act_dim}), got {action.shape}")
        bad = ~np.isfinite(action)
        if bad.any():
            order = self.plant.action_order
            names = [f"{'BDk'[j % 3]}_{order[j // 3]}" for j in range(self.act_dim)]
            where = [(int(i), names[j]) for i, j in np.argwhere(bad)[:10]]
            raise ValueError(f"non-finite action entries (saccade, parameter): {where}")
        n_clipped = np.sum(np.abs(action) > 1.0, axis=1)
        a = np.clip(action, -1.0, 1.0)
        frac = 0.5 * (a + 1.0)
        x = self._lo + frac * (self._hi - self._lo)
        if self._log.any():  # lo (hi/lo)^frac on the log-mapped columns
            c = self._log
            x[:, c] = self._lo[c] * (self._hi[c] / self._lo[c]) ** frac[:, c]
        x = x.reshape(-1, self.n_motors, 3)[:, self._motor_to_act]  # (N, motor, (B, D, k))
        params = {"B": x[..., 0], "D": x[..., 1] + self.primary_deg, "k": x[..., 2]}
        return params, n_clipped

    def params_to_action(self, B, D_deg, k) -> np.ndarray:
        """Inverse of :meth:`action_to_params` (parameters (N, M) in the motor order)."""
        D_deg = np.asarray(D_deg, dtype=float) - self.primary_deg
        x = np.stack(np.broadcast_arrays(B, D_deg, k), axis=-1)[:, self._act_to_motor]
        x = x.reshape(-1, self.act_dim)
        frac = (x - self._lo) / (self._hi - self._lo)
        if self._log.any():
            c = self._log
            frac[:, c] = np.log(x[:, c] / self._lo[c]) / np.log(self._hi[c] / self._lo[c])
        return 2.0 * frac - 1.0

    def _command_deg(self, t, u0_deg, B, D_deg, k) -> np.ndarray:
        """u(t) (..., len(t), M) in deg: eq. 4, or the configured ``pulse`` shape's closed form."""
        if self.config.pulse == "paper":
            return pulse.pulse_step(t, u0_deg, B, D_deg, k)
        return pulse.get_shape(self.config.pulse).command(t, u0_deg, B, D_deg, k)

    def commands(self, u0_deg, B, D_deg, k) -> np.ndarray:
        """Motor commands u(t) (N, T+1, M) in rad from pulse-step parameters (eq. 4, or the
        closed form of the configured ``pulse`` shape)."""
        return np.radians(self._command_deg(self.t, u0_deg, B, D_deg, k))

    def command_settled(self, u0_deg, B, D_deg, k, rel: float = 0.05,
                        tol_deg: float = 0.5) -> np.ndarray:
        """Whether each saccade's command has reached its D by the end of the horizon,
        ``|u_m(T) - D_m| <= rel |D_m - u0_m| + tol_deg`` on every motor (eq. 4), (N,) bool.
        D is u(inf) (eq. 5), not u(T): a pulse with k well below B overshoots D in command and
        returns slowly, and a saccade scored at T before that passes through the goal and
        drifts on after the horizon."""
        u0_deg, D_deg = np.asarray(u0_deg, dtype=float), np.asarray(D_deg, dtype=float)
        u_end = self._command_deg(self.t[-1:], u0_deg, B, D_deg, k)[..., 0, :]
        return np.all(np.abs(u_end - D_deg) <= rel * np.abs(D_deg - u0_deg) + tol_deg, axis=-1)

    def pulses(self, u0_deg, B, D_deg, k) -> np.ndarray:
        """The pulse p(t) alone (N, T+1, M) in deg, of the configured shape (eq. 3)."""
        return pulse.get_shape(self.config.pulse).pulse(self.t, u0_deg, B, D_deg, k)

    # ------------------------------------------------------------- simulate
    def run(
        self,
        params: dict[str, np.ndarray],
        quat0: np.ndarray,
        omega0: np.ndarray,
        u0_deg: np.ndarray,
        goal_deg: np.ndarray,
        n_clipped: np.ndarray | None = None,
    ) -> SaccadeResult:
        """Simulate saccades from the given starts and score them (eqs. 7-12)."""
        B, D, k = params["B"], params["D"], params["k"]
        u0_deg, goal_deg = np.asarray(u0_deg, dtype=float), np.asarray(goal_deg, dtype=float)
        n = B.shape[0]
        if n < 1:  # an empty batch would reach MuJoCo's rollout (a segmentation fault)
            raise ValueError("a batch of saccades needs at least one row, got 0")
        u = np.empty((n, self.steps + 1, self.n_motors))

        def command(rows):
            u[rows] = self.commands(u0_deg[rows], B[rows], D[rows], k[rows])

        self.rollout.map_rows(command, n)
        traj = self.rollout.simulate(u, quat0, omega0)
        rotvec = np.empty(traj.quat.shape[:-1] + (3,))
        wanted = set(self.reward.weights)
        noisy = (noise.saccade_variance(self, traj, params, quat0, omega0, u0_deg)
                 if wanted & {noise.NAME, noise.RELATIVE_NAME} else None)  # (N,) deg^2
        whole = noise.MotorNoise.from_weights(self.config.weights)
        parts = {src: noise.saccade_variance(self, traj, params, quat0, omega0, u0_deg,
                                             noise.source_noise(whole, src))
                 for src in noise.SOURCES
                 if any(noise.SOURCE_COSTS[c][1] == src for c in wanted & set(noise.SOURCE_COSTS))}

        w = self.config.weights

        def score(rows):  # metrics and costs of saccades ``rows``, on views of traj
            part = traj.rows(rows)
            met = metrics.saccade_metrics(part, goal_deg[rows],
                                          threshold_deg_s=w.duration_threshold_deg_s)
            if w.duration == "movement":  # eqs. 9-10 on the movement-based duration
                t_d = met["movement_duration_s"]
                t_energy = np.where(np.isnan(met["movement_onset_s"]), 0.0,
                                    met["movement_offset_s"])
            else:
                t_d = t_energy = met["settling_time_s"]
            costs = self.reward.costs(reward.SaccadeContext(
                trajectory=part, goal=np.radians(goal_deg[rows]), u0_deg=u0_deg[rows],
                B=B[rows], D_deg=D[rows], k=k[rows], t_d=t_d, t_energy=t_energy,
                metrics=met, shape=self.config.pulse, plant=self.plant, beta=w.beta,
                overshoot=met["overshoot_pct"] / 100.0, primary_tension=self.primary_tension,
                energy_scale=self.config.energy_scale, force_scale=self.config.force_scale,
                endpoint_variance=None if noisy is None else noisy[rows],
                source_variance={src: v[rows] for src, v in parts.items()} or None))
            rotvec[rows] = part.rotvec
            return met, costs

        parts = self.rollout.map_rows(score, n)
        traj.__dict__["rotvec"] = rotvec  # the cache the chunks filled
        met = {key: np.concatenate([p[0][key] for p in parts]) for key in parts[0][0]}
        costs = {key: np.concatenate([p[1][key] for p in parts]) for key in parts[0][1]}
        r = self.reward.total(costs)
        diverged = traj.diverged | ~np.isfinite(r)
        r = np.where(diverged, -self.config.divergence_penalty, r)
        return SaccadeResult(
            trajectory=traj,
            reward=r,
            costs=costs,
            metrics=met,
            params={"B": B, "D": D, "k": k},
            goal_deg=np.array(goal_deg, dtype=float),  # a copy: the chain state changes
            n_clipped=np.zeros(len(r), int) if n_clipped is None else n_clipped,
            diverged=diverged,
        )

    def step(self, action, quat0, omega0, u0_deg, goal_deg) -> SaccadeResult:
        params, n_clipped = self.action_to_params(action)
        return self.run(params, quat0, omega0, u0_deg, goal_deg, n_clipped)

    # ---------------------------------------------------------------- state
    def observation(self, quat0, u0_deg, goal_deg) -> np.ndarray:
        """State of eq. 1, scaled: (N, 3 + M + 2) float32 (motors relative to primary)."""
        cfg = self.config
        rot = np.degrees(rotations.quat_to_rotvec(quat0)) / cfg.obs_scale_rot_deg
        u0 = np.asarray(u0_deg) - self.primary_deg
        mot = u0[:, self._act_to_motor] / cfg.obs_scale_motor_deg
        goal = np.asarray(goal_deg) / cfg.obs_scale_goal_deg
        obs = np.concatenate([rot, mot, goal], axis=1)
        return np.clip(obs, -OBS_BOUND, OBS_BOUND).astype(np.float32)


def dims(config: SaccadeConfig | None = None) -> tuple[int, int]:
    """(state, action) dimensions of the task on ``config``'s plant: (3 + M + 2, 3 M)."""
    from eyesim.plant import describe, load_model
    m = describe(load_model((config or SaccadeConfig()).model_file)).n_motors
    return 3 + m + 2, 3 * m


def equilibrium_quat(
    u_deg: np.ndarray, rollout: BatchRollout, duration: float = 4.0
) -> np.ndarray:
    """Settled eye orientations (N, 4) for motors held at ``u_deg`` (N, M) deg."""
    u_deg = np.atleast_2d(u_deg)
    steps = int(round(duration / rollout.dt))
    u = np.repeat(np.radians(u_deg)[:, None], steps + 1, axis=1)
    traj = rollout.simulate(u, np.tile([1.0, 0, 0, 0], (len(u_deg), 1)))
    return traj.quat[:, -1]


def rest_quat(u_deg: np.ndarray, rollout: BatchRollout, fallback_s: float = 4.0) -> np.ndarray:
    """The eye's static equilibria (N, 4) for motors held at ``u_deg`` (N, M) deg, without
    simulating (:meth:`~eyesim.rollout.BatchRollout.rest_quat`, Newton on the strings' net
    torque): the limit of :func:`equilibrium_quat` as the settling time grows. An eye the
    solver does not bring to a stable rest is settled by :func:`equilibrium_quat` over
    ``fallback_s`` instead."""
    u_deg = np.atleast_2d(np.asarray(u_deg, dtype=float))
    quat, ok = rollout.rest_quat(np.radians(u_deg))
    if not ok.all():
        quat[~ok] = equilibrium_quat(u_deg[~ok], rollout, fallback_s)
    return quat


#: How a restart settles the eye (``Restarts.settle``, ``train.restart_settle``).
RESTART_SETTLES = ("solve", "simulate")


@dataclass(frozen=True)
class Restarts:
    """Random restarts of training chains (``train.restart_fraction``, ``restart_range_deg``).

    After each saccade a chain starts over, with probability ``fraction``, with its motors
    uniform in primary +- ``range_deg`` deg and the eye at rest there: starts off the policy's
    own end points (e.g. twisted ones), as :mod:`bench.learning`'s yardstick has. 0 (the
    default): chains only return to primary. ``settle``: ``"solve"`` (the default) finds the
    static equilibrium (:func:`rest_quat`, 14-37 x less CPU, docs/speed.md); ``"simulate"``
    holds the motors for ``settle_s`` of plant time (:func:`equilibrium_quat`; eye3's slow
    torsional mode leaves up to 0.012 deg from the equilibrium after 2.4 s, 2 deg after 0.8 s).
    Both draw the same motor angles from the chains' RNGs; their starts differ by that
    settling residue only.
    """

    fraction: float = 0.0
    range_deg: float = 15.0
    settle_s: float = 2.4
    settle: str = "solve"

    def __post_init__(self):
        if not (math.isfinite(self.fraction) and 0.0 <= self.fraction <= 1.0):
            raise ValueError(f"restart fraction must be in [0, 1], got {self.fraction!r}")
        if not (math.isfinite(self.range_deg) and self.range_deg >= 0.0):
            raise ValueError(f"restart range must be a finite angle >= 0 deg, got "
                             f"{self.range_deg!r}")
        if not (math.isfinite(self.settle_s) and self.settle_s > 0.0):
            raise ValueError(f"restart settle time must be > 0 s, got {self.settle_s!r}")
        if self.settle not in RESTART_SETTLES:
            raise ValueError(f"restart settle must be one of {RESTART_SETTLES}, got "
                             f"{self.settle!r}")


class SaccadeBatch:
    """The chain state of ``n`` independent saccade sequences, each with its own RNG.

    ``config`` (default: the task's) sets when the eye returns to primary and, unless
    ``goal_sampler`` is given (:mod:`eyesim.goals`), how goals are drawn
    (:class:`~eyesim.goals.UniformGoals` of its ranges); a test set may use other limits than
    training on the same task.
    """

    def __init__(self, task: SaccadeTask, n: int, config: SaccadeConfig | None = None,
                 goal_sampler: goals.GoalSampler | None = None,
                 restarts: Restarts | None = None):
        self.task = task
        self.config = config or task.config
        self.goal_sampler = goal_sampler or goals.UniformGoals.from_config(self.config)
        self.restarts = restarts or Restarts()
        self.n = _count(n, "the number of sequences")
        self.quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        self.omega = np.zeros((n, 3))
        self.u_deg = np.tile(task.primary_deg, (n, 1))
        self.goal_deg = np.zeros((n, 2))
        self.rngs = [np.random.default_rng() for _ in range(n)]

    def seed(self, seed: int | None) -> None:
        base = np.random.SeedSequence(seed) if seed is None else None
        for i in range(self.n):
            self.rngs[i] = np.random.default_rng(
                base.spawn(1)[0] if base is not None else seed + i
            )

    def to_primary(self, mask: np.ndarray) -> None:
        self.quat[mask] = [1.0, 0.0, 0.0, 0.0]
        self.omega[mask] = 0.0
        self.u_deg[mask] = self.task.primary_deg

    def draw_goals(self, idx) -> None:
        """A new goal for each chain of ``idx``, from the goal sampler and the chain's RNG
        (ValueError from the sampler, naming its settings, when it finds none)."""
        start = np.degrees(rotations.quat_to_rotvec(self.quat))[:, 1:3]
        for i in np.atleast_1d(idx):
            self.goal_deg[i] = self.goal_sampler.draw(self.rngs[i], start[i])

    def apply_options(self, i: int, options: dict | None) -> bool:
        """Fix the start and/or goal of sequence ``i``; return True when the goal was given.

        Options: ``goal`` (r_y, r_z) deg; ``start`` either ``"primary"`` or a dict with
        ``u_deg`` (M,) in the motor order and optionally ``rotvec_deg`` (if absent, the eye
        starts settled at the equilibrium of those motor angles).
        """
        if not options:
            return False
        unknown = set(options) - {"goal", "start"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; use 'goal', 'start'")
        start = options.get("start")
        if start is not None:
            if isinstance(start, str):
                if start != "primary":
                    raise ValueError(f"start must be 'primary' or a dict, got {start!r}")
                self.to_primary(np.arange(self.n) == i)
            else:
                u = np.asarray(start["u_deg"], dtype=float)
                if "rotvec_deg" in start:
                    q = rotations.rotvec_to_quat(np.radians(start["rotvec_deg"]))
                else:
                    q = equilibrium_quat(u[None], self.task.rollout)[0]
                self.quat[i], self.omega[i], self.u_deg[i] = q, 0.0, u
        goal = options.get("goal")
        if goal is not None:
            g = np.asarray(goal, dtype=float)
            if g.shape != (2,) or not np.all(np.isfinite(g)):
                raise ValueError(f"goal must be two finite numbers (r_y, r_z) deg, got {goal!r}")
            self.goal_deg[i] = g
            return True
        return False

    def observe(self) -> np.ndarray:
        return self.task.observation(self.quat, self.u_deg, self.goal_deg)

    def state_dict(self) -> dict:
        """The chain state (orientations, velocities, motors, goals, RNG states): with
        :meth:`load_state_dict`, a resumed chain continues exactly."""
        return {"quat": self.quat.copy(), "omega": self.omega.copy(),
                "u_deg": self.u_deg.copy(), "goal_deg": self.goal_deg.copy(),
                "rngs": [r.bit_generator.state for r in self.rngs]}

    def load_state_dict(self, state: Mapping) -> None:
        """Restore :meth:`state_dict`; ValueError when it is of another batch size or plant."""
        arrays = {k: np.array(state[k], dtype=float) for k in ("quat", "omega", "u_deg",
                                                               "goal_deg")}
        shapes = {"quat": (self.n, 4), "omega": (self.n, 3), "u_deg": self.u_deg.shape,
                  "goal_deg": (self.n, 2)}
        for k, shape in shapes.items():
            if arrays[k].shape != shape:
                raise ValueError(f"chain state {k!r} has shape {arrays[k].shape}, this env "
                                 f"needs {shape} (another num_envs or plant?)")
        if len(state["rngs"]) != self.n:
            raise ValueError(f"chain state holds {len(state['rngs'])} RNGs, need {self.n}")
        self.quat, self.omega, self.u_deg, self.goal_deg = (
            arrays[k] for k in ("quat", "omega", "u_deg", "goal_deg"))
        for rng, st in zip(self.rngs, state["rngs"], strict=True):
            rng.bit_generator.state = st

    def step(self, action: np.ndarray) -> SaccadeResult:
        """Run one saccade per sequence and chain: the next start is this end."""
        res = self.task.step(action, self.quat, self.omega, self.u_deg, self.goal_deg)
        traj = res.trajectory
        self.quat = traj.quat[:, -1].copy()
        self.omega = traj.omega[:, -1].copy()
        self.u_deg = np.degrees(traj.u[:, -1])
        lim = self.config.reset_limit_deg
        end = np.degrees(traj.rotvec[:, -1, 1:3])  # cached: the metrics computed it
        away = np.any(np.abs(end) > lim, axis=1)
        # a slow pulse-step may leave a motor far beyond D (e.g. opposed vertical motors,
        # which only twist the eye): keep motor states, and so the observation, bounded
        off = self.u_deg - self.task.primary_deg
        away |= np.any(np.abs(off) > self.config.motor_reset_limit_deg, axis=1)
        self.to_primary(res.diverged | away)
        self._restart()
        return res

    def _restart(self) -> None:
        """:class:`Restarts`: each chain, with its own RNG, restarts at rest at random motor
        angles with probability ``fraction`` (no draw at all when it is 0), or at primary
        when that equilibrium lies beyond ``reset_limit_deg``."""
        frac = self.restarts.fraction
        if frac <= 0.0:
            return
        idx = [i for i in range(self.n) if self.rngs[i].random() < frac]
        if not idx:
            return
        lim = self.restarts.range_deg
        u = np.array([self.task.primary_deg + self.rngs[i].uniform(-lim, lim, self.task.n_motors)
                      for i in idx])
        if self.restarts.settle == "solve":
            self.quat[idx] = rest_quat(u, self.task.rollout, self.restarts.settle_s)
        else:
            self.quat[idx] = equilibrium_quat(u, self.task.rollout, self.restarts.settle_s)
        self.omega[idx] = 0.0
        self.u_deg[idx] = u
        gaze = np.degrees(rotations.quat_to_rotvec(self.quat[idx]))[:, 1:3]
        out = np.zeros(self.n, bool)  # an equilibrium beyond the limits: primary instead
        out[idx] = np.any(np.abs(gaze) > self.config.reset_limit_deg, axis=1)
        self.to_primary(out)


def _info(res: SaccadeResult, i: int) -> dict:
    """The info dict of saccade ``i`` of a batch result (plain floats / small arrays)."""
    traj = res.trajectory
    info = {f"cost_{k}": float(v[i]) for k, v in res.costs.items()}
    info.update({k: float(v[i]) for k, v in res.metrics.items()})
    info.update(
        {
            "final_rotvec_deg": np.degrees(traj.rotvec[i, -1]),
            "final_er": traj.er[i, -1],
            "final_quat": traj.quat[i, -1],
            "final_u_deg": np.degrees(traj.u[i, -1]),
            "goal_deg": res.goal_deg[i].copy(),
            "B": res.params["B"][i],
            "D_deg": res.params["D"][i],
            "k": res.params["k"][i],
            "n_clipped": int(res.n_clipped[i]),
            "diverged": bool(res.diverged[i]),
        }
    )
    return info


def _is_real(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def _motors(plant: str) -> tuple[str, ...]:
    """The motor names of the shipped plant ``plant``'s own model."""
    path = model_file(plant)
    return PlantDescription.from_model(load_model(path), source=str(path)).motor_names


def _count(value, name: str) -> int:
    """``value`` as an integer >= 1; ValueError naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _real_array(value, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float array of exactly ``shape``; ValueError naming ``name`` otherwise."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        raise ValueError(f"{name} must be an array of shape {shape} of real numbers, got "
                         f"{value!r:.80}") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr.astype(float)


def _in_range(value, name: str, shape: tuple[int, ...], limit: float,
              centre: np.ndarray | None = None) -> np.ndarray:
    x = _real_array(value, name, shape)
    off = x if centre is None or not np.any(centre) else x - centre
    if not np.all(np.isfinite(x)) or np.any(np.abs(off) > limit):
        where = "" if centre is None or not np.any(centre) else \
            f" of the primary angles {np.round(centre, 3).tolist()}"
        raise ValueError(f"{name} must be finite and within +-{limit:g} deg{where}, got "
                         f"{x.tolist()}")
    return x


def check_seed(seed) -> None:
    """A reset seed is None or an integer >= 0."""
    if seed is not None and (not isinstance(seed, (int, np.integer)) or isinstance(seed, bool)
                             or seed < 0):
        raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")


def check_options(options, cfg: SaccadeConfig, primary_deg=None) -> dict | None:
    """Reset options, validated: ``goal`` (r_y, r_z) within +-``goal_range_deg``; ``start``
    ``"primary"`` or ``{"u_deg": (M,) motor angles within +-motor_reset_limit_deg of the
    plant's ``primary_deg`` (default: eye3's, three zeros), "rotvec_deg": optional, each
    component within +-reset_limit_deg}``. ValueError naming the option."""
    primary = np.zeros(3) if primary_deg is None else np.asarray(primary_deg, dtype=float)
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a dict with keys 'goal', 'start', got {options!r:.80}")
    unknown = set(options) - {"goal", "start"}
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(map(str, unknown))}; use 'goal', "
                         "'start'")
    out: dict = {}
    start = options.get("start")
    if isinstance(start, str) and start == "primary":
        out["start"] = start
    elif isinstance(start, Mapping):
        bad = set(start) - {"u_deg", "rotvec_deg"}
        if bad or "u_deg" not in start:
            raise ValueError(f"options['start'] must hold 'u_deg' ({len(primary)} motor angles) "
                             "deg and optionally "
                             f"'rotvec_deg', got keys {sorted(map(str, start))}")
        out["start"] = {"u_deg": _in_range(start["u_deg"], "options['start']['u_deg']",
                                           primary.shape, cfg.motor_reset_limit_deg, primary)}
        if start.get("rotvec_deg") is not None:
            out["start"]["rotvec_deg"] = _in_range(
                start["rotvec_deg"], "options['start']['rotvec_deg']", (3,), cfg.reset_limit_deg)
    elif start is not None:
        raise ValueError(f"options['start'] must be 'primary' or a dict with 'u_deg', got "
                         f"{start!r:.80}")
    if options.get("goal") is not None:
        out["goal"] = _in_range(options["goal"], "options['goal']", (2,), cfg.goal_range_deg)
    return out


def _with_overrides(config: SaccadeConfig | dict | None, overrides: dict) -> SaccadeConfig:
    """``config`` (a SaccadeConfig, a mapping or None) with keyword ``overrides`` applied."""
    if isinstance(config, SaccadeConfig):
        if not overrides:
            return config
        config = {f.name: getattr(config, f.name) for f in fields(config)}  # shallow
    return SaccadeConfig.from_dict({**(config or {}), **overrides})


def _spaces(task: SaccadeTask) -> tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(task.obs_dim,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(task.act_dim,), dtype=np.float32)
    return obs, act


class SaccadeEnv(gym.Env):
    """One saccade per episode (``terminated=True`` after every step); see the module doc."""

    metadata = {"render_modes": []}

    def __init__(self, config: SaccadeConfig | dict | None = None, *,
                 goal_sampler: goals.GoalSampler | None = None,
                 reward_fn: reward.Reward | None = None, **overrides):
        config = _with_overrides(config, overrides)
        if config.nthread is None:  # one saccade per call: threads would only cost
            config = replace(config, nthread=1)
        self.config = config
        self.task = SaccadeTask(config, reward_fn=reward_fn)
        self.batch = SaccadeBatch(self.task, 1, goal_sampler=goal_sampler)
        self.observation_space, self.action_space = _spaces(self.task)
        self.last_result: SaccadeResult | None = None
        self._goal_fixed = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        check_seed(seed)
        options = check_options(options, self.config, self.task.primary_deg)
        super().reset(seed=seed)
        if seed is not None:
            self.batch.seed(seed)
            self.batch.to_primary(np.array([True]))
        if not self.batch.apply_options(0, options):  # validated above
            self.batch.draw_goals(0)
        return self.batch.observe()[0], {}

    def apply_options(self, options) -> bool:
        options = check_options(options, self.config, self.task.primary_deg)
        return self.batch.apply_options(0, options)

    def step(self, action):
        res = self.batch.step(_real_array(action, "action", (self.task.act_dim,))[None])
        self.last_result = res
        return self.batch.observe()[0], float(res.reward[0]), True, False, _info(res, 0)

    def close(self):
        self.task.rollout.close()


class SaccadeVectorEnv(VectorEnv):
    """``num_envs`` saccade sequences stepped in one batched rollout (same-step autoreset).

    Every episode is one step, so each ``step`` returns the reward of the saccades just made
    and, as observation, the start state of the next saccade with its new goal (autoreset in
    the same step). ``info["final_obs"]`` is the chain state after the saccade with the old
    goal (after a return to primary, if the eye left the range, or a random restart, see
    :class:`Restarts`); the true end orientation is in the trajectory (``last_result``).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, config: SaccadeConfig | dict | None = None, *,
                 goal_sampler: goals.GoalSampler | None = None,
                 reward_fn: reward.Reward | None = None, restarts: Restarts | None = None,
                 **overrides):
        num_envs = _count(num_envs, "num_envs")  # before the model loads: a cheap refusal
        config = _with_overrides(config, overrides)
        self.config = config
        self.num_envs = num_envs
        self.task = SaccadeTask(config, reward_fn=reward_fn)
        self.batch = SaccadeBatch(self.task, self.num_envs, goal_sampler=goal_sampler,
                                  restarts=restarts)
        self.single_observation_space, self.single_action_space = _spaces(self.task)
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, self.num_envs
        )
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.last_result: SaccadeResult | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        check_seed(seed)
        options = check_options(options, self.config, self.task.primary_deg)
        if seed is not None:
            self.batch.seed(seed)
            self.batch.to_primary(np.ones(self.num_envs, bool))
            self.action_space.seed(seed)
            self.observation_space.seed(seed)
        fixed = [self.batch.apply_options(i, options) for i in range(self.num_envs)]
        self.batch.draw_goals([i for i in range(self.num_envs) if not fixed[i]])
        return self.batch.observe(), {}

    def step(self, actions):
        res = self.batch.step(_real_array(actions, "actions", (self.num_envs, self.task.act_dim)))
        self.last_result = res
        final_obs = self.batch.observe()
        self.batch.draw_goals(range(self.num_envs))
        obs = self.batch.observe()
        n = self.num_envs
        info = {f"cost_{k}": v for k, v in res.costs.items()}
        info.update(res.metrics)
        info.update(n_clipped=res.n_clipped, diverged=res.diverged, final_obs=final_obs)
        info.update({f"_{k}": np.ones(n, bool) for k in list(info)})
        return (
            obs,
            res.reward.astype(np.float64),
            np.ones(n, bool),
            np.zeros(n, bool),
            info,
        )

    def state_dict(self) -> dict:
        """The chains' state, for an exact resume (:meth:`SaccadeBatch.state_dict`)."""
        return self.batch.state_dict()

    def load_state_dict(self, state: Mapping) -> None:
        self.batch.load_state_dict(state)

    def close_extras(self, **kwargs):
        self.task.rollout.close()
