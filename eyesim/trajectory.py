"""The one trajectory structure shared by metrics, reward, analysis and recording.

A :class:`Trajectory` holds a batch of ``N`` simulated saccades sampled at the same
``T + 1`` instants ``t_k = k dt`` (k = 0 .. T; sample 0 is the start state). Fields and
units (SI; angles in radians):

======== ============== ===========================================================
field    shape          meaning
======== ============== ===========================================================
t        (T+1,)         time since saccade onset, s
quat     (N, T+1, 4)    eye orientation from primary, quaternion (w, x, y, z)
omega    (N, T+1, 3)    eye angular velocity in the head frame, rad/s
u        (N, T+1, M)    motor angles, rad, in the plant's motor order (eye3: H, R, L)
length   (N, T+1, S)    string path lengths, m, in the plant's string order
                        (eye3: MR, LR, SO, IR, SR, IO)
tension  (N, T+1, S)    string tensions k max(L - L0, 0), N
diverged (N,)           non-finite state, reset by MuJoCo (time stopped), or speed > 1e4 rad/s
======== ============== ===========================================================

Derived views (cached properties: treat a Trajectory as read-only) give the
Euler-Rodrigues vector ``er`` (tan(theta/2) n) and
the rotation vector ``rotvec`` (axis * angle, rad), both (N, T+1, 3), and degrees helpers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from eyesim import rotations


@dataclass
class Trajectory:
    t: np.ndarray
    quat: np.ndarray
    omega: np.ndarray
    u: np.ndarray
    length: np.ndarray
    tension: np.ndarray
    diverged: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.diverged is None:
            self.diverged = np.zeros(self.quat.shape[0], dtype=bool)

    @property
    def n(self) -> int:
        """Number of saccades in the batch."""
        return self.quat.shape[0]

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @cached_property
    def er(self) -> np.ndarray:
        """Euler-Rodrigues vector tan(theta/2) n, (N, T+1, 3), dimensionless."""
        return rotations.quat_to_er(self.quat)

    @cached_property
    def rotvec(self) -> np.ndarray:
        """Rotation vector theta n (axis * angle), (N, T+1, 3), rad."""
        return rotations.quat_to_rotvec(self.quat)

    @property
    def rotvec_deg(self) -> np.ndarray:
        """Rotation vector in degrees (axis * angle), the default unit of figures."""
        return np.degrees(self.rotvec)

    @property
    def u_deg(self) -> np.ndarray:
        return np.degrees(self.u)

    @property
    def speed_deg(self) -> np.ndarray:
        """Eye speed |omega| in deg/s, (N, T+1)."""
        return np.degrees(np.linalg.norm(self.omega, axis=-1))

    def __getitem__(self, idx) -> Trajectory:
        """Select saccades (first axis) and keep the time grid."""
        idx = np.atleast_1d(np.arange(self.n)[idx])
        return Trajectory(
            t=self.t,
            quat=self.quat[idx],
            omega=self.omega[idx],
            u=self.u[idx],
            length=self.length[idx],
            tension=self.tension[idx],
            diverged=self.diverged[idx],
        )

    def rows(self, sl: slice) -> Trajectory:
        """Saccades ``sl`` (a slice) as views, no copy; cached views come along as views."""
        view = Trajectory(t=self.t, quat=self.quat[sl], omega=self.omega[sl], u=self.u[sl],
                          length=self.length[sl], tension=self.tension[sl],
                          diverged=self.diverged[sl])
        for name in ("er", "rotvec"):
            if name in self.__dict__:
                view.__dict__[name] = self.__dict__[name][sl]
        return view

    @staticmethod
    def concatenate(trajs: list[Trajectory]) -> Trajectory:
        """Join batches that share one time grid."""
        return Trajectory(
            t=trajs[0].t,
            **{
                name: np.concatenate([getattr(tr, name) for tr in trajs], axis=0)
                for name in ("quat", "omega", "u", "length", "tension", "diverged")
            },
        )
