"""Per-saccade measurements (paper eqs. 8-12; conventions: docs/reference/human.md).

The functions work on plain arrays with any leading batch axes: vector traces are
``(..., T, 3)`` (time second to last), scalar traces ``(..., T)`` (time last), and the
time grid ``t`` is ``(T,)`` in s. Orientation traces ``v`` may be rotation vectors
(axis * angle) or Euler-Rodrigues vectors, in any angle unit; results keep that unit.
:func:`saccade_metrics` applies them to a :class:`~eyesim.trajectory.Trajectory`.

Time derivatives use ``np.gradient`` (second-order accurate, also at the two ends), so
traces need at least 3 samples.
"""

from __future__ import annotations

import numpy as np

from eyesim import rotations
from eyesim.trajectory import Trajectory


def _d_dt(t: np.ndarray, x: np.ndarray, axis: int) -> np.ndarray:
    """Time derivative of samples ``x`` on the grid ``t`` along ``axis``."""
    return np.gradient(x, np.asarray(t, dtype=float), axis=axis, edge_order=2)


def displacement(v: np.ndarray) -> np.ndarray:
    """Displacement from the start, ``a(t) = |v(t) - v(0)|`` (eq. 12): (..., T, 3) -> (..., T).

    ``v`` is any orientation vector trace (rotation vector or Euler-Rodrigues vector).
    """
    v = np.asarray(v, dtype=float)
    return np.linalg.norm(v - v[..., :1, :], axis=-1)


def amplitude(v: np.ndarray) -> np.ndarray:
    """Final displacement ``a_f = a(t_end)`` (the last sample): ``(..., T, 3) -> (...)``."""
    return displacement(v)[..., -1]


def settling_time(t: np.ndarray, v: np.ndarray, band: float = 0.05, atol: float = 1e-9):
    """Settling time (95% for ``band = 0.05``; paper eq. 10's ``t_d``).

    The earliest sample time after which the displacement ``a(t)`` stays within
    ``[(1 - band) a_f, (1 + band) a_f]``, ``a_f = a(t_end)``. As in the reference code, scan
    backward for the last sample outside the band; the settling time is the time of the
    sample after it, or ``t[0]`` (normally 0) if no sample is outside. Saccades with
    ``a_f <= atol`` (the caller's unit; no movement) get ``t[0]``, non-finite traces NaN.
    ``(..., T, 3) -> (...)``, s.
    """
    return _settling_from_displacement(np.asarray(t, dtype=float), displacement(v), band, atol)


def _settling_from_displacement(t, a, band, atol):
    a_f = a[..., -1:]
    outside = np.abs(a - a_f) > band * a_f
    n = a.shape[-1]
    last_out = n - 1 - np.argmax(outside[..., ::-1], axis=-1)
    idx = np.where(outside.any(axis=-1), np.minimum(last_out + 1, n - 1), 0)
    idx = np.where(a_f[..., 0] > atol, idx, 0)
    return np.where(np.isnan(a_f[..., 0]), np.nan, t[idx])


def movement_times(t: np.ndarray, speed: np.ndarray, threshold: float = 30.0):
    """Movement onset and offset by a speed threshold (human studies; docs/reference/human.md).

    Onset: the first up-crossing of ``threshold`` (``t[0]`` if the trace starts above it);
    offset: the *last* down-crossing (``t[-1]`` if still above at the end), so a return
    movement after an overshoot belongs to the saccade. Both linearly interpolated between
    samples. ``speed`` ``(..., T)`` and ``threshold`` in one unit (e.g. deg/s); NaN for
    traces that never exceed the threshold or are not finite. ``-> (onset, offset)``, s.
    """
    t = np.asarray(t, dtype=float)
    s = np.asarray(speed, dtype=float)
    n = s.shape[-1]
    above = s > threshold
    moved = above.any(axis=-1) & np.all(np.isfinite(s), axis=-1)
    k = np.argmax(above, axis=-1)  # first sample above
    j = n - 1 - np.argmax(above[..., ::-1], axis=-1)  # last sample above
    take = np.take_along_axis
    kp, jn = np.maximum(k - 1, 0), np.minimum(j + 1, n - 1)
    s_kp, s_k = take(s, kp[..., None], -1)[..., 0], take(s, k[..., None], -1)[..., 0]
    s_j, s_jn = take(s, j[..., None], -1)[..., 0], take(s, jn[..., None], -1)[..., 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        f_on = np.where(k > 0, (threshold - s_kp) / (s_k - s_kp), 0.0)
        f_off = np.where(jn > j, (s_j - threshold) / (s_j - s_jn), 0.0)
    onset = t[kp] + f_on * (t[k] - t[kp])
    offset = t[j] + f_off * (t[jn] - t[j])
    return np.where(moved, onset, np.nan), np.where(moved, offset, np.nan)


def movement_duration(t: np.ndarray, speed: np.ndarray, threshold: float = 30.0):
    """Movement-based duration ``offset - onset`` of :func:`movement_times` (s), ``(...)``.

    0 for a trace that never exceeds ``threshold`` (no movement; finite, so that a reward
    built on it stays finite), NaN for a non-finite trace.
    """
    onset, offset = movement_times(t, speed, threshold)
    s = np.asarray(speed, dtype=float)
    return np.where(np.isnan(onset), np.where(np.all(np.isfinite(s), axis=-1), 0.0, np.nan),
                    offset - onset)


def overshoot(v: np.ndarray, atol: float = 1e-9) -> np.ndarray:
    """Overshoot ``max_t a(t) / a_f - 1`` as a fraction (paper eq. 12): ``(..., T, 3) -> (...)``.

    It is >= 0 and 0 when the trace never exceeds its final displacement. Saccades with
    ``a_f <= atol`` (the caller's unit; no movement) get 0, non-finite traces NaN.
    """
    return _overshoot_from_displacement(displacement(v), atol)


def _overshoot_from_displacement(a, atol):
    a_f = a[..., -1]
    ratio = a.max(axis=-1) / np.maximum(a_f, atol)
    return np.where(a_f > atol, np.maximum(ratio - 1.0, 0.0), np.where(np.isnan(a_f), np.nan, 0.0))


def overshoot_pct(v: np.ndarray, atol: float = 1e-9) -> np.ndarray:
    """Overshoot in percent, ``100 (max_t a(t) / a_f - 1)`` (docs/reference/human.md)."""
    return 100.0 * overshoot(v, atol)


def accuracy_error(v_final: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Final accuracy error in the yaw/pitch plane, torsion excluded (paper eq. 8).

    ``sqrt((v_y - g_y)^2 + (v_z - g_z)^2)`` for final orientations ``v_final`` (..., 3) and
    goals ``goal`` (..., 2) = ``(g_y, g_z)`` (a (..., 3) goal's x is ignored). Same unit as
    the inputs (the paper reports degrees): ``-> (...)``.
    """
    v_final = np.asarray(v_final, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if goal.shape[-1] == 3:
        goal = goal[..., 1:]
    return np.linalg.norm(v_final[..., 1:] - goal, axis=-1)


def speed(omega: np.ndarray) -> np.ndarray:
    """Eye speed ``|omega(t)|`` in the caller's unit: ``(..., T, 3) -> (..., T)``."""
    omega = np.asarray(omega, dtype=float)
    return np.sqrt(np.einsum("...i,...i->...", omega, omega))


def peak_velocity(omega: np.ndarray) -> np.ndarray:
    """Peak eye speed ``max_t |omega(t)|`` in the caller's unit: ``(..., T, 3) -> (...)``."""
    return speed(omega).max(axis=-1)


def track_velocity_from_omega(quat: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Track speed from the head-frame angular velocity: ``|dg/dt| = |omega x g|``.

    The line of sight ``g = R(q) e_x`` moves with ``dg/dt = omega x g`` (rigid rotation), so
    this is :func:`track_velocity` without finite differences; same unit as ``omega``.
    ``quat (..., T, 4)``, ``omega (..., T, 3) -> (..., T)``.
    """
    g = rotations.gaze_direction(quat)
    w = np.asarray(omega, dtype=float)
    cx = w[..., 1] * g[..., 2]
    cx -= w[..., 2] * g[..., 1]
    cy = w[..., 2] * g[..., 0]
    cy -= w[..., 0] * g[..., 2]
    cz = w[..., 0] * g[..., 1]
    cz -= w[..., 1] * g[..., 0]
    cx *= cx  # in place, the same operations in the same order as the textbook expression
    cy *= cy
    cz *= cz
    cx += cy
    cx += cz
    return np.sqrt(cx, out=cx)


def track_velocity(t: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Track speed ``|dg/dt|`` of the line of sight ``g = R(q) e_x`` (rad/s).

    The speed of the 2-D gaze direction (docs/reference/human.md; paper Fig. 9); torsion about the
    line of sight does not move it. Quaternions ``(..., T, 4) -> (..., T)``.
    """
    g = rotations.gaze_direction(quat)
    return np.linalg.norm(_d_dt(t, g, axis=-2), axis=-1)


def peak_track_velocity(t: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Peak track speed ``max_t |dg/dt|`` (rad/s): ``(..., T, 4) -> (...)``."""
    return track_velocity(t, quat).max(axis=-1)


def angular_velocity_from_er(t: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Head-fixed angular velocity from Euler-Rodrigues vectors ``r = tan(theta/2) n``.

    ``w = 2 (dr/dt + r x dr/dt) / (1 + |r|^2)`` (docs/reference/human.md), ``dr/dt`` by finite
    differences; rad/s for ``t`` in s. ``(..., T, 3) -> (..., T, 3)``.
    """
    r = np.asarray(r, dtype=float)
    return rotations.er_angular_velocity(r, _d_dt(t, r, axis=-2))


def torsion_during(v: np.ndarray, start_idx: int = 0) -> np.ndarray:
    """Transient torsion: peak ``|v_x(t) - v_x(t_start)|`` over samples ``>= start_idx``.

    ``v`` (..., T, 3) in any orientation unit (x = torsion about the primary line of
    sight); ``-> (...)``.
    """
    vx = np.asarray(v, dtype=float)[..., start_idx:, 0]
    return np.abs(vx - vx[..., :1]).max(axis=-1)


def torsion_final(v: np.ndarray) -> np.ndarray:
    """Final torsion ``v_x(t_end)`` (the last sample): ``(..., T, 3) -> (...)``."""
    return np.asarray(v, dtype=float)[..., -1, 0]


def saccade_metrics(
    traj: Trajectory, goal_deg: np.ndarray, band: float = 0.05, atol_deg: float = 1e-9,
    threshold_deg_s: float = 30.0,
) -> dict[str, np.ndarray]:
    """Per-saccade figures of a trajectory batch, each an array (N,).

    Angles come from ``traj.rotvec_deg`` (axis * angle, degrees); ``goal_deg`` is (N, 2) =
    (r_y, r_z) of the goals in degrees (axis * angle). ``band`` is the settling band
    (0.05: 95% settling) and ``atol_deg`` the amplitude below which a saccade counts as
    no movement (:func:`settling_time`, :func:`overshoot`). Keys: ``amplitude_deg``,
    ``settling_time_s``, ``overshoot_pct``, ``accuracy_error_deg``, ``peak_velocity_deg_s``
    (from ``traj.omega``), ``peak_track_velocity_deg_s``, ``torsion_transient_deg``,
    ``torsion_final_deg``, ``movement_onset_s`` / ``offset_s`` / ``duration_s`` and
    ``slack_time_s`` (:func:`slack_time`).
    """
    v = traj.rotvec_deg
    a = displacement(v)  # once: amplitude, settling and overshoot all read it
    spd = np.degrees(speed(traj.omega))
    onset, offset = movement_times(traj.t, spd, threshold_deg_s)
    return {
        "amplitude_deg": a[..., -1],
        "settling_time_s": _settling_from_displacement(traj.t, a, band, atol_deg),
        "overshoot_pct": 100.0 * _overshoot_from_displacement(a, atol_deg),
        "accuracy_error_deg": accuracy_error(v[..., -1, :], goal_deg),
        "peak_velocity_deg_s": np.degrees(peak_velocity(traj.omega)),
        "peak_track_velocity_deg_s": np.degrees(
            track_velocity_from_omega(traj.quat, traj.omega).max(axis=-1)
        ),
        "torsion_transient_deg": torsion_during(v),
        "torsion_final_deg": torsion_final(v),
        "movement_onset_s": onset,
        "movement_offset_s": offset,
        "movement_duration_s": np.where(np.isnan(onset) & np.all(np.isfinite(spd), axis=-1),
                                        0.0, offset - onset),
        "slack_time_s": _slack_time(traj.t, traj.slack),
    }


def slack_time(t: np.ndarray, tension: np.ndarray) -> np.ndarray:
    """Time (s) during which at least one string or cable is slack (tension exactly 0: the
    tension-only law exerts nothing, so the eye has lost that string's pull), (N,)."""
    return _slack_time(t, np.asarray(tension) <= 0.0)


def _slack_time(t: np.ndarray, slack: np.ndarray) -> np.ndarray:
    """:func:`slack_time` from the strings' slack mask (N, T+1, S)."""
    return np.count_nonzero(np.any(slack, axis=-1), axis=-1) * float(t[1] - t[0])
