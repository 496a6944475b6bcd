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
tension  (N, T+1, S)    string tensions k max(L - L0, 0), N (given, or on first use)
diverged (N,)           non-finite state, reset by MuJoCo (time stopped), or speed > 1e4 rad/s
======== ============== ===========================================================

Derived views (cached properties: treat a Trajectory as read-only) give the
Euler-Rodrigues vector ``er`` (tan(theta/2) n) and
the rotation vector ``rotvec`` (axis * angle, rad), both (N, T+1, 3), and degrees helpers.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from eyesim import rotations


class Trajectory:
    """A batch of saccades on one time grid (module doc). ``tension`` is either given or
    computed from ``length`` on first use by ``string_law`` (an object with
    ``tension(length, out=None)``, :class:`eyesim.plant.StringLaw`): the batched rollout
    leaves it to the callers that read it, since the reward needs only its last sample
    (:attr:`tension_final`) and :func:`metrics.slack_time` only which strings are slack."""

    def __init__(self, t: np.ndarray, quat: np.ndarray, omega: np.ndarray, u: np.ndarray,
                 length: np.ndarray, tension: np.ndarray | None = None,
                 diverged: np.ndarray | None = None, string_law=None) -> None:
        if tension is None and string_law is None:
            raise ValueError("a Trajectory needs its tensions or the string law that gives them")
        self.t, self.quat, self.omega, self.u, self.length = t, quat, omega, u, length
        self.string_law = string_law
        if tension is not None:
            self.__dict__["tension"] = tension
        self.diverged = (np.zeros(quat.shape[0], dtype=bool) if diverged is None
                         else diverged)

    @cached_property
    def tension(self) -> np.ndarray:
        """String tensions (N, T+1, S), N: given, or ``string_law`` of ``length``."""
        return self.string_law.tension(self.length)

    @property
    def tension_final(self) -> np.ndarray:
        """Tensions at the last sample (N, S), N, without computing the rest."""
        if "tension" in self.__dict__:  # given or computed (without a law it is given)
            return self.tension[:, -1]
        return self.string_law.tension(self.length[:, -1])

    @property
    def slack(self) -> np.ndarray:
        """Whether each string is slack (tension exactly 0), (N, T+1, S) bool. From the
        lengths when the tensions are not computed: k max(L - L0, 0) = 0 iff L <= L0."""
        if "tension" in self.__dict__:
            return self.tension <= 0.0
        return self.string_law.slack(self.length)

    def __repr__(self) -> str:
        return (f"Trajectory(n={self.n}, samples={len(self.t)}, "
                f"strings={self.length.shape[-1]}, diverged={int(np.sum(self.diverged))})")

    def _with(self, sel) -> dict:
        """Constructor keywords of the saccades ``sel``; tensions only if computed."""
        kw = dict(t=self.t, quat=self.quat[sel], omega=self.omega[sel], u=self.u[sel],
                  length=self.length[sel], diverged=self.diverged[sel],
                  string_law=self.string_law)
        if "tension" in self.__dict__:
            kw["tension"] = self.__dict__["tension"][sel]
        return kw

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
        return Trajectory(**self._with(np.atleast_1d(np.arange(self.n)[idx])))

    def rows(self, sl: slice) -> Trajectory:
        """Saccades ``sl`` (a slice) as views, no copy; cached views come along as views."""
        view = Trajectory(**self._with(sl))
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
