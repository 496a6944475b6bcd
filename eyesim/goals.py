"""Where saccade goals come from: a goal sampler is injected into the task's chains.

A sampler draws one goal (r_y, r_z) in degrees for a chain whose eye starts at ``start``
(r_y, r_z) deg, from that chain's own random generator, so chains stay independent and
reproducible. :class:`UniformGoals` is the training distribution of docs/reference/human.md (and the
standard chained test set's): yaw and pitch uniform in +-range, redrawn until the amplitude lies in
[min, max]. A new distribution is a class with the same ``draw`` method.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

#: Goal draws per saccade before :meth:`UniformGoals.draw` gives up.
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
