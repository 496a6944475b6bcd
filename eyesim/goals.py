"""Where saccade goals come from: a goal sampler is injected into the task's chains.

A sampler draws one goal (r_y, r_z) in degrees for a chain whose eye starts at ``start``
(r_y, r_z) deg, from that chain's own random generator, so chains stay independent and
reproducible. :class:`UniformGoals` is the training distribution of docs/reference/human.md (and the
standard chained test set's): yaw and pitch uniform in +-range, redrawn until the amplitude lies in
[min, max]. Uniform over the area makes the amplitude's density grow with the amplitude: from
primary, goals 3-5 deg away are 0.8 % of the draws, while most natural human saccades are under
15 deg (Bahill, Adler & Stark 1975, Invest Ophthalmol 14: 468-469). :class:`LogAmplitudeGoals`
draws the amplitude log-uniformly instead (every factor of amplitude equally often), and
:class:`MixedGoals` mixes two samplers (``train.small_goal_fraction``). A new distribution is a
class with the same ``draw`` method.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

#: Goal draws per saccade before a sampler's ``draw`` gives up.
GOAL_DRAWS = 10_000


class GoalSampler(Protocol):
    def draw(self, rng: np.random.Generator, start: np.ndarray) -> np.ndarray:
        """One goal (2,) deg for a saccade starting at ``start`` (2,) deg."""
        ...


@dataclass(frozen=True)
class UniformGoals:
    """docs/reference/human.md: yaw, pitch uniform in +-``range_deg``, redrawn until the goal lies
    ``min_amplitude_deg`` to ``max_amplitude_deg`` from the start."""

    range_deg: float = 40.0
    min_amplitude_deg: float = 3.0
    max_amplitude_deg: float = 60.0

    @classmethod
    def from_config(cls, cfg) -> UniformGoals:
        """From a task config's ``goal_range_deg``, ``min_amplitude_deg``, ``max_amplitude_deg``."""
        return cls(cfg.goal_range_deg, cfg.min_amplitude_deg, cfg.max_amplitude_deg)

    def draw(self, rng: np.random.Generator, start: np.ndarray) -> np.ndarray:
        """Raises ValueError, naming the settings, when :data:`GOAL_DRAWS` draws find none."""
        for _ in range(GOAL_DRAWS):
            g = rng.uniform(-self.range_deg, self.range_deg, size=2)
            dist = np.hypot(*(g - start))
            if self.min_amplitude_deg <= dist <= self.max_amplitude_deg:
                return g
        raise ValueError(
            f"no goal within goal_range_deg={self.range_deg} lies "
            f"min_amplitude_deg={self.min_amplitude_deg} to max_amplitude_deg="
            f"{self.max_amplitude_deg} from the start (r_y, r_z) = "
            f"({start[0]:.1f}, {start[1]:.1f}) deg after {GOAL_DRAWS} draws")


@dataclass(frozen=True)
class LogAmplitudeGoals:
    """Amplitude log-uniform in [``min_amplitude_deg``, ``max_amplitude_deg``], direction
    uniform in (-180, 180] deg, redrawn until yaw and pitch lie within +-``range_deg``."""

    range_deg: float = 40.0
    min_amplitude_deg: float = 2.0
    max_amplitude_deg: float = 60.0

    def __post_init__(self):
        if not 0 < self.min_amplitude_deg < self.max_amplitude_deg:
            raise ValueError(f"need 0 < min_amplitude_deg < max_amplitude_deg, got "
                             f"{self.min_amplitude_deg!r}, {self.max_amplitude_deg!r}")

    def draw(self, rng: np.random.Generator, start: np.ndarray) -> np.ndarray:
        """Raises ValueError, naming the settings, when :data:`GOAL_DRAWS` draws find none."""
        lo, hi = np.log(self.min_amplitude_deg), np.log(self.max_amplitude_deg)
        for _ in range(GOAL_DRAWS):
            amplitude = np.exp(rng.uniform(lo, hi))
            direction = rng.uniform(-np.pi, np.pi)
            g = start + amplitude * np.array([np.cos(direction), np.sin(direction)])
            if np.all(np.abs(g) <= self.range_deg):
                return g
        raise ValueError(
            f"no goal within goal_range_deg={self.range_deg} lies {self.min_amplitude_deg}-"
            f"{self.max_amplitude_deg} deg from the start (r_y, r_z) = "
            f"({start[0]:.1f}, {start[1]:.1f}) deg after {GOAL_DRAWS} draws")


@dataclass(frozen=True)
class MixedGoals:
    """Each goal from ``second`` with probability ``fraction``, else from ``first``: one uniform
    number from the chain's generator chooses, then the chosen sampler draws."""

    first: GoalSampler
    second: GoalSampler
    fraction: float

    def __post_init__(self):
        if not 0.0 <= self.fraction <= 1.0:
            raise ValueError(f"fraction must be in [0, 1], got {self.fraction!r}")

    def draw(self, rng: np.random.Generator, start: np.ndarray) -> np.ndarray:
        chosen = self.second if rng.uniform() < self.fraction else self.first
        return chosen.draw(rng, start)


def training_goals(cfg, small_fraction: float = 0.0, small_min_deg: float = 2.0) -> GoalSampler:
    """The training distribution: :class:`UniformGoals` of the task config ``cfg``, with a
    fraction ``small_fraction`` of :class:`LogAmplitudeGoals` from ``small_min_deg`` to the
    config's maximum amplitude. ``small_fraction=0`` is :class:`UniformGoals` itself, so that the
    chains draw exactly the random numbers they drew before the mixture existed."""
    uniform = UniformGoals.from_config(cfg)
    if small_fraction == 0.0:
        return uniform
    return MixedGoals(uniform, LogAmplitudeGoals(cfg.goal_range_deg, small_min_deg,
                                                 cfg.max_amplitude_deg), small_fraction)
