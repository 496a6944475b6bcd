"""Evaluation against the paper's Table I and human saccades: pure functions, no I/O.

Per-saccade figures (accuracy error, settling time, overshoot, energy, peak velocity,
amplitude) come in as arrays from the caller (``eyesim.metrics``); anything needed from the
trajectories themselves is read through :class:`eyesim.trajectory.Trajectory` properties.

Conventions (``docs/reference/human.md``, ``docs/reference/plant.md``): head-fixed Listing frame, x
forward, +r_z turns gaze left (horizontal component), +r_y turns gaze down (vertical
component), r_x is cyclotorsion. Torsion is reported in two named units:

* ``*_deg``: axis * angle degrees, the rotation vector ``theta n`` times 180/pi;
* ``*_er_deg``: Euler-Rodrigues "degrees", ``tan(theta/2) n`` times 180/pi, which is about
  half the axis * angle value for small angles (the unit the paper's Table I plots r in).

Every fit returns a plain dict (JSON-friendly). A fit that cannot be made (too few points,
degenerate data, optimiser failure) returns NaNs and a ``reason`` string instead of raising;
``reason`` is ``None`` on success.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import optimize, stats

from eyesim.trajectory import Trajectory

# ---------------------------------------------------------------------------------------
# Reference figures
# ---------------------------------------------------------------------------------------

#: The paper's Table I (1000 chained saccades after 300,000 training episodes), typed in
#: from docs/reference/human.md ("The paper's Table I"), which copies the paper's
#: Table I. Torsion columns are the paper's own unit (r plotted in degrees); energy is in
#: the paper's stated kJ kg^-1 m^-2. Rows: full reward, lambda_f = 0, lambda_o = 0,
#: lambda_e = 0.
PAPER_TABLE1: dict[str, dict[str, float]] = {
    "full": {
        "accuracy_error_deg": 0.64,
        "settling_time_s": 0.41,
        "listing_mean_deg": -0.08,
        "listing_sd_deg": 0.58,
        "overshoot_pct": 0.0,
        "energy": 3.0,
    },
    "no_force": {
        "accuracy_error_deg": 0.27,
        "settling_time_s": 0.37,
        "listing_mean_deg": 1.87,
        "listing_sd_deg": 0.76,
        "overshoot_pct": 0.3,
        "energy": 2.0,
    },
    "no_overshoot": {
        "accuracy_error_deg": 0.51,
        "settling_time_s": 0.19,
        "listing_mean_deg": 0.04,
        "listing_sd_deg": 0.68,
        "overshoot_pct": 2.8,
        "energy": 3.0,
    },
    "no_energy": {
        "accuracy_error_deg": 0.63,
        "settling_time_s": 0.37,
        "listing_mean_deg": 0.01,
        "listing_sd_deg": 0.60,
        "overshoot_pct": 0.0,
        "energy": 57.0,
    },
}

#: Human figures as (low, high) bands, typed in from docs/reference/human.md
#: ("Human saccades"): main sequence Vmax 450-750 deg/s, C 6-15 deg and coil saturation
#: 502 +- 32 deg/s (Bahill, Clark & Stark 1975; Collewijn, Erkelens & Steinman 1988);
#: saturation ratio V(40)/V(10) 1.3-1.6 (derived there from that band); duration
#: D0 20-30 ms, d 2-3 ms/deg for velocity-threshold durations (Carpenter; Collewijn 1988);
#: Listing's plane thickness SD < 1 deg and transient torsion up to 2 deg (Tweed & Vilis;
#: Straumann et al. 1995). Skewness is given there only as "about 0.45 for A <= 10 deg,
#: falling to about 0.20 for A >= 50 deg" (Collewijn 1988); the +-0.05 bands around those
#: figures are our tolerance, not a published range.
HUMAN_BAND: dict[str, tuple[float, float]] = {
    "vmax_deg_s": (450.0, 750.0),
    "c_deg": (6.0, 15.0),
    "saturation_velocity_deg_s": (502.0 - 32.0, 502.0 + 32.0),
    "saturation_ratio": (1.3, 1.6),
    "d0_ms": (20.0, 30.0),
    "d_ms_per_deg": (2.0, 3.0),
    "skewness_small": (0.40, 0.50),
    "skewness_large": (0.15, 0.25),
    "listing_sd_deg": (0.0, 1.0),
    "transient_torsion_deg": (0.0, 2.0),
}


def verdict(value, low: float, high: float) -> str:
    """``"inside"`` if ``low <= value <= high``, ``"outside"`` if not, ``"n/a"`` for NaN/None."""
    if value is None:
        return "n/a"
    value = float(value)
    if np.isnan(value):
        return "n/a"
    return "inside" if low <= value <= high else "outside"


# ---------------------------------------------------------------------------------------
# Listing's plane
# ---------------------------------------------------------------------------------------

_PLANE_KEYS = ("a0", "a1", "a2", "thickness", "tilt_deg")


def listing_plane_fit(v: np.ndarray) -> dict:
    """Least-squares Listing's plane ``x = a0 + a1 y + a2 z`` on rotation vectors
    (docs/reference/human.md).

    ``v`` is ``(..., 3)`` (x torsion, y vertical, z horizontal) in any one unit; it is
    flattened and non-finite rows are dropped. Returns ``a0`` (unit of ``v``), ``a1``,
    ``a2`` (dimensionless), ``thickness`` = SD of the residuals (unit of ``v``, ``n - 3``
    degrees of freedom), ``tilt_deg`` = angle between the plane's normal ``(1, -a1, -a2)``
    and the line of sight, ``n`` and ``reason``.
    """
    v = np.asarray(v, dtype=float).reshape(-1, 3)
    v = v[np.all(np.isfinite(v), axis=1)]
    n = len(v)
    out = {k: float("nan") for k in _PLANE_KEYS}
    out.update(n=n, reason=None)
    if n < 4:
        out["reason"] = f"need at least 4 finite points, got {n}"
        return out
    design = np.column_stack([np.ones(n), v[:, 1], v[:, 2]])
    coef, _, rank, _ = np.linalg.lstsq(design, v[:, 0], rcond=None)
    if rank < 3:
        out["reason"] = "degenerate (y, z) spread: plane not determined"
        return out
    resid = v[:, 0] - design @ coef
    out.update(
        a0=float(coef[0]),
        a1=float(coef[1]),
        a2=float(coef[2]),
        thickness=float(np.sqrt(np.sum(resid**2) / (n - 3))),
        tilt_deg=float(np.degrees(np.arctan(np.hypot(coef[1], coef[2])))),
    )
    return out


def _torsion_vectors(traj: Trajectory, unit: str) -> np.ndarray:
    """Orientation vectors in degrees: ``"rotvec"`` (axis * angle) or ``"er"`` (tan(theta/2) n)."""
    if unit == "rotvec":
        return traj.rotvec_deg
    if unit == "er":
        return np.degrees(traj.er)
    raise ValueError(f"unit must be 'rotvec' or 'er', got {unit!r}")


def listing_plane(traj: Trajectory, unit: str = "rotvec", which: str = "all") -> dict:
    """Fit Listing's plane (:func:`listing_plane_fit`) to a batch's orientations in degrees.

    ``unit``: ``"rotvec"`` (axis * angle degrees) or ``"er"`` (Euler-Rodrigues "degrees").
    ``which``: ``"all"`` samples of every saccade or only the ``"endpoints"`` (last sample).
    """
    v = _torsion_vectors(traj, unit)
    if which == "endpoints":
        v = v[:, -1, :]
    elif which != "all":
        raise ValueError(f"which must be 'all' or 'endpoints', got {which!r}")
    return listing_plane_fit(v)


def transient_torsion(traj: Trajectory) -> dict[str, np.ndarray]:
    """Per-saccade peak torsion change ``max_t |r_x(t) - r_x(0)|``, (N,), in both units.

    Keys ``"deg"`` (axis * angle degrees) and ``"er_deg"`` (Euler-Rodrigues "degrees").
    """
    out = {}
    for key, unit in (("deg", "rotvec"), ("er_deg", "er")):
        rx = _torsion_vectors(traj, unit)[..., 0]
        out[key] = np.max(np.abs(rx - rx[:, :1]), axis=1)
    return out


# ---------------------------------------------------------------------------------------
# Table I
# ---------------------------------------------------------------------------------------


def _nanmean(x) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if x.size else float("nan")


def table1_row(
    accuracy_error_deg: np.ndarray,
    settling_time_s: np.ndarray,
    overshoot_pct: np.ndarray,
    energy: np.ndarray,
    traj: Trajectory,
    exclude_diverged: bool = True,
) -> dict:
    """One row of the paper's Table I from per-saccade figures (N,) and their trajectories.

    Means of the per-saccade arrays are over their finite values. Listing's-plane columns:
    mean and SD (ddof 1) of r_x over all samples, i.e. distance to the fixed plane r_x = 0
    (which the paper's non-zero means imply), plus the residual SD about a fitted plane
    (:func:`listing_plane_fit`) over all samples and over endpoints only; each in axis *
    angle degrees (``*_deg``) and Euler-Rodrigues "degrees" (``*_er_deg``). With
    ``exclude_diverged`` the saccades flagged ``traj.diverged`` are left out of everything;
    ``n_saccades`` counts those used and ``n_diverged`` those flagged. The caller adds
    ``energy_unit``.
    """
    keep = ~np.asarray(traj.diverged, dtype=bool) if exclude_diverged else np.ones(traj.n, bool)
    per_saccade = {
        "accuracy_error_deg": accuracy_error_deg,
        "settling_time_s": settling_time_s,
        "overshoot_pct": overshoot_pct,
        "energy": energy,
    }
    means = {}
    for name, x in per_saccade.items():
        x = np.asarray(x, dtype=float)
        if x.shape != (traj.n,):
            raise ValueError(f"{name} has shape {x.shape}, expected ({traj.n},)")
        means[name] = _nanmean(x[keep])
    sub = traj[keep]

    row = {
        "accuracy_error_deg": means["accuracy_error_deg"],
        "settling_time_s": means["settling_time_s"],
    }
    for suffix, unit in (("deg", "rotvec"), ("er_deg", "er")):
        rx = _torsion_vectors(sub, unit)[..., 0].ravel()
        rx = rx[np.isfinite(rx)]
        row[f"listing_mean_{suffix}"] = float(np.mean(rx)) if rx.size else float("nan")
        row[f"listing_sd_{suffix}"] = float(np.std(rx, ddof=1)) if rx.size > 1 else float("nan")
    for suffix, unit in (("deg", "rotvec"), ("er_deg", "er")):
        row[f"listing_fit_sd_{suffix}"] = listing_plane(sub, unit, "all")["thickness"]
    for suffix, unit in (("deg", "rotvec"), ("er_deg", "er")):
        row[f"listing_endpoint_sd_{suffix}"] = listing_plane(sub, unit, "endpoints")["thickness"]
    row.update(
        overshoot_pct=means["overshoot_pct"],
        energy=means["energy"],
        n_saccades=int(np.count_nonzero(keep)),
        n_diverged=int(np.count_nonzero(traj.diverged)),
    )
    return row


# ---------------------------------------------------------------------------------------
# Main sequence
# ---------------------------------------------------------------------------------------


def main_sequence(amplitude_deg, vmax: float, c: float) -> np.ndarray:
    """Main sequence ``V = Vmax (1 - exp(-A / C))`` (Bahill et al. 1975; docs/reference/human.md)"""
    return vmax * (1.0 - np.exp(-np.asarray(amplitude_deg, dtype=float) / c))


def saturation_ratio(
    vmax: float, c: float, a_high_deg: float = 40.0, a_low_deg: float = 10.0
) -> float:
    """Saturation test ``V(a_high) / V(a_low)`` of the main sequence (human 1.3-1.6; linear 4)."""
    if not (np.isfinite(vmax) and np.isfinite(c)) or c <= 0:
        return float("nan")
    return float(main_sequence(a_high_deg, vmax, c) / main_sequence(a_low_deg, vmax, c))


def _ci(value: float, se: float, dof: int, confidence: float) -> list[float]:
    half = stats.t.ppf(0.5 * (1.0 + confidence), dof) * se
    return [float(value - half), float(value + half)]


def _r2(y: np.ndarray, y_hat: np.ndarray) -> float:
    sst = np.sum((y - np.mean(y)) ** 2)
    return float(1.0 - np.sum((y - y_hat) ** 2) / sst) if sst > 0 else float("nan")


def fit_main_sequence(
    amplitude_deg: np.ndarray,
    peak_velocity_deg_s: np.ndarray,
    confidence: float = 0.95,
    p0: tuple[float, float] | None = None,
    min_points: int = 5,
) -> dict:
    """Fit ``V = Vmax (1 - exp(-A / C))`` with ``scipy.optimize.curve_fit``.

    Points with non-finite values or non-positive amplitude are dropped. Confidence intervals
    are ``estimate +- t_{dof} * SE`` with SE from the covariance and ``dof = n - 2``.
    Returns ``vmax`` (deg/s), ``vmax_ci``, ``c`` (deg), ``c_ci``, ``r2``, ``rmse_deg_s``,
    ``saturation_ratio`` (:func:`saturation_ratio`), ``n`` and ``reason``.
    """
    a = np.asarray(amplitude_deg, dtype=float).ravel()
    v = np.asarray(peak_velocity_deg_s, dtype=float).ravel()
    ok = np.isfinite(a) & np.isfinite(v) & (a > 0)
    a, v = a[ok], v[ok]
    n = len(a)
    nan2 = [float("nan")] * 2
    out = {
        "vmax": float("nan"), "vmax_ci": nan2, "c": float("nan"), "c_ci": list(nan2),
        "r2": float("nan"), "rmse_deg_s": float("nan"), "saturation_ratio": float("nan"),
        "n": n, "reason": None,
    }  # fmt: skip
    if n < max(min_points, 3):
        out["reason"] = f"need at least {max(min_points, 3)} valid points, got {n}"
        return out
    if np.ptp(a) == 0:
        out["reason"] = "all amplitudes equal: Vmax and C not separable"
        return out
    if p0 is None:
        p0 = (1.2 * max(np.max(v), 1e-9), max(float(np.median(a)), 1e-3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optimize.OptimizeWarning)
        try:
            popt, pcov = optimize.curve_fit(
                main_sequence, a, v, p0=p0, bounds=([0.0, 1e-9], [np.inf, np.inf])
            )
        except (RuntimeError, ValueError) as err:
            out["reason"] = f"curve_fit failed: {err}"
            return out
    vmax, c = (float(p) for p in popt)
    pred = main_sequence(a, vmax, c)
    out.update(
        vmax=vmax,
        c=c,
        r2=_r2(v, pred),
        rmse_deg_s=float(np.sqrt(np.mean((v - pred) ** 2))),
        saturation_ratio=saturation_ratio(vmax, c),
    )
    se = np.sqrt(np.diag(pcov)) if np.all(np.isfinite(pcov)) else np.full(2, np.nan)
    if not np.all(np.isfinite(se)):
        out["reason"] = "covariance not estimated: confidence intervals undefined"
        return out
    out["vmax_ci"] = _ci(vmax, se[0], n - 2, confidence)
    out["c_ci"] = _ci(c, se[1], n - 2, confidence)
    return out


# ---------------------------------------------------------------------------------------
# Duration and skewness from a velocity threshold
# ---------------------------------------------------------------------------------------


def threshold_crossings(
    t: np.ndarray, speed_deg_s: np.ndarray, threshold_deg_s: float = 30.0
) -> tuple[np.ndarray, np.ndarray]:
    """Onset and offset times of each saccade by a velocity threshold, linearly interpolated.

    ``speed_deg_s`` is ``(T+1,)`` or ``(N, T+1)`` on the grid ``t``. Onset: the first
    crossing above ``threshold_deg_s`` (``t[0]`` if already above); offset: the first
    crossing back to or below it after the onset. NaN where the speed never exceeds the
    threshold, or never falls back within the window.
    """
    t = np.asarray(t, dtype=float)
    s = np.atleast_2d(np.asarray(speed_deg_s, dtype=float))
    rows = np.arange(s.shape[0])
    idx = np.arange(s.shape[1])
    above = s > threshold_deg_s
    k = np.argmax(above, axis=1)
    has_on = above.any(axis=1)
    kp = np.maximum(k - 1, 0)
    s0, s1 = s[rows, kp], s[rows, k]
    frac = np.where(k > 0, (threshold_deg_s - s0) / np.where(k > 0, s1 - s0, 1.0), 0.0)
    onset = np.where(has_on, t[kp] + frac * (t[k] - t[kp]), np.nan)

    after = ~above & (idx[None, :] > k[:, None])
    j = np.argmax(after, axis=1)
    has_off = has_on & after.any(axis=1)
    jp = np.maximum(j - 1, 0)
    s0, s1 = s[rows, jp], s[rows, j]
    frac = np.where(has_off, (s0 - threshold_deg_s) / np.where(has_off, s0 - s1, 1.0), 0.0)
    offset = np.where(has_off, t[jp] + frac * (t[j] - t[jp]), np.nan)
    return onset, offset


def velocity_threshold_duration(
    t: np.ndarray, speed_deg_s: np.ndarray, threshold_deg_s: float = 30.0
) -> np.ndarray:
    """Saccade duration (s), (N,): offset - onset of :func:`threshold_crossings`.

    This is the usual human criterion (a velocity threshold, docs/reference/human.md), not the 95%
    settling time of the reward.
    """
    onset, offset = threshold_crossings(t, speed_deg_s, threshold_deg_s)
    return offset - onset


def _linear_fit(x, y, confidence: float, min_points: int) -> dict:
    """Straight line ``y = b0 + b1 x`` (``scipy.stats.linregress``) with t-distribution CIs."""
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    n = len(x)
    nan2 = [float("nan")] * 2
    out = {"b0": float("nan"), "b0_ci": nan2, "b1": float("nan"), "b1_ci": list(nan2),
           "r2": float("nan"), "n": n, "reason": None}  # fmt: skip
    if n < max(min_points, 3):
        out["reason"] = f"need at least {max(min_points, 3)} valid points, got {n}"
        return out
    if np.ptp(x) == 0:
        out["reason"] = "all x equal: slope not determined"
        return out
    res = stats.linregress(x, y)
    out.update(
        b0=float(res.intercept),
        b1=float(res.slope),
        b0_ci=_ci(res.intercept, res.intercept_stderr, n - 2, confidence),
        b1_ci=_ci(res.slope, res.stderr, n - 2, confidence),
        r2=float(res.rvalue**2),
    )
    return out


def fit_duration(
    amplitude_deg: np.ndarray,
    duration_s: np.ndarray,
    confidence: float = 0.95,
    min_points: int = 5,
) -> dict:
    """Linear duration law ``D = D0 + d A`` (Carpenter; docs/reference/human.md) with CIs.

    Returns ``d0_ms``, ``d0_ci``, ``d_ms_per_deg``, ``d_ci``, ``r2``, ``n`` and ``reason``.
    """
    fit = _linear_fit(amplitude_deg, 1e3 * np.asarray(duration_s, float), confidence, min_points)
    return {
        "d0_ms": fit["b0"],
        "d0_ci": fit["b0_ci"],
        "d_ms_per_deg": fit["b1"],
        "d_ci": fit["b1_ci"],
        "r2": fit["r2"],
        "n": fit["n"],
        "reason": fit["reason"],
    }


def skewness(t: np.ndarray, speed_deg_s: np.ndarray, threshold_deg_s: float = 30.0) -> np.ndarray:
    """Skewness = acceleration time / duration per saccade (Collewijn 1988), (N,).

    Acceleration time: from the threshold onset to the peak speed between onset and offset
    (peak time refined by a 3-point parabola); duration: :func:`velocity_threshold_duration`.
    """
    t = np.asarray(t, dtype=float)
    s = np.atleast_2d(np.asarray(speed_deg_s, dtype=float))
    onset, offset = threshold_crossings(t, s, threshold_deg_s)
    inside = (t[None, :] >= np.nan_to_num(onset, nan=np.inf)[:, None]) & (
        t[None, :] <= np.nan_to_num(offset, nan=-np.inf)[:, None]
    )
    masked = np.where(inside, s, -np.inf)
    p = np.argmax(masked, axis=1)
    rows = np.arange(s.shape[0])
    interior = (p > 0) & (p < s.shape[1] - 1)
    pm, pp = np.clip(p - 1, 0, None), np.clip(p + 1, None, s.shape[1] - 1)
    ym, y0, yp = s[rows, pm], s[rows, p], s[rows, pp]
    curv = ym - 2.0 * y0 + yp
    shift = np.where(interior & (curv < 0), 0.5 * (ym - yp) / np.where(curv < 0, curv, -1.0), 0.0)
    t_peak = np.interp(p + shift, np.arange(len(t)), t)
    return (t_peak - onset) / (offset - onset)


def fit_skewness(
    amplitude_deg: np.ndarray,
    skewness_values: np.ndarray,
    small_max_deg: float = 10.0,
    large_min_deg: float = 30.0,
    confidence: float = 0.95,
    min_points: int = 5,
) -> dict:
    """Skewness against amplitude: a linear fit and binned means (human: falls with A).

    Returns ``intercept``, ``intercept_ci``, ``slope_per_deg``, ``slope_ci``, ``r2``,
    ``mean_small`` / ``n_small`` (A <= ``small_max_deg``), ``mean_large`` / ``n_large``
    (A >= ``large_min_deg``), ``n`` and ``reason`` (of the linear fit).
    """
    a = np.asarray(amplitude_deg, dtype=float).ravel()
    k = np.asarray(skewness_values, dtype=float).ravel()
    fit = _linear_fit(a, k, confidence, min_points)
    ok = np.isfinite(a) & np.isfinite(k)
    small = ok & (a <= small_max_deg)
    large = ok & (a >= large_min_deg)
    return {
        "intercept": fit["b0"],
        "intercept_ci": fit["b0_ci"],
        "slope_per_deg": fit["b1"],
        "slope_ci": fit["b1_ci"],
        "r2": fit["r2"],
        "mean_small": _nanmean(k[small]),
        "n_small": int(np.count_nonzero(small)),
        "mean_large": _nanmean(k[large]),
        "n_large": int(np.count_nonzero(large)),
        "n": fit["n"],
        "reason": fit["reason"],
    }


# ---------------------------------------------------------------------------------------
# Component cross-coupling (Fig. 11)
# ---------------------------------------------------------------------------------------


def component_peak_velocities(traj: Trajectory) -> dict[str, np.ndarray]:
    """Per-saccade peak component speeds (deg/s), (N,), from ``np.gradient`` of ``rotvec_deg``.

    ``"horizontal"``: max |d r_z/dt| (+r_z turns gaze left); ``"vertical"``: max |d r_y/dt|
    (+r_y turns gaze down).
    """
    rate = np.gradient(traj.rotvec_deg, traj.t, axis=1)
    return {
        "horizontal": np.nanmax(np.abs(rate[..., 2]), axis=1),
        "vertical": np.nanmax(np.abs(rate[..., 1]), axis=1),
    }


def cross_coupling(
    horizontal_peak_velocity: np.ndarray,
    vertical_component_deg: np.ndarray,
    horizontal_component_deg: float = 20.0,
) -> dict:
    """Component cross-coupling of oblique saccades (paper Fig. 11; Smit et al. 1990).

    Saccades share one horizontal component (20 deg leftward in Fig. 11) and differ in their
    vertical component. The horizontal peak velocity is divided by that of the purely
    horizontal saccade (vertical component 0; linearly interpolated if absent, averaged if
    repeated) and set beside two models: ``cos(direction)``, direction =
    ``atan2(vertical, |horizontal|)`` (straight saccades whose vector peak velocity does not
    depend on amplitude, the paper's dotted line) and 1 (independent component generators).
    Returns arrays ``vertical_deg`` (sorted), ``direction_deg``, ``relative``, ``cos_model``,
    ``independent_model``, and ``rms_to_cos``, ``rms_to_one``, ``nearer`` ("cos", "one",
    or "n/a"), ``reason``.
    """
    hv = np.asarray(horizontal_peak_velocity, dtype=float).ravel()
    vc = np.asarray(vertical_component_deg, dtype=float).ravel()
    ok = np.isfinite(hv) & np.isfinite(vc)
    order = np.argsort(vc[ok], kind="stable")
    hv, vc = hv[ok][order], vc[ok][order]
    direction = np.arctan2(vc, abs(horizontal_component_deg))
    out = {
        "vertical_deg": vc,
        "direction_deg": np.degrees(direction),
        "relative": np.full_like(hv, np.nan),
        "cos_model": np.cos(direction),
        "independent_model": np.ones_like(hv),
        "rms_to_cos": float("nan"),
        "rms_to_one": float("nan"),
        "nearer": "n/a",
        "reason": None,
    }
    if hv.size == 0:
        out["reason"] = "no finite points"
        return out
    at_zero = vc == 0
    if at_zero.any():
        ref = float(np.mean(hv[at_zero]))
    elif vc[0] < 0 < vc[-1]:
        uniq, inv = np.unique(vc, return_inverse=True)
        ref = float(np.interp(0.0, uniq, np.bincount(inv, hv) / np.bincount(inv)))
    else:
        out["reason"] = "no purely horizontal saccade and 0 not bracketed: no reference"
        return out
    if not ref > 0:
        out["reason"] = f"reference horizontal peak velocity {ref} is not positive"
        return out
    rel = hv / ref
    rms_cos = float(np.sqrt(np.mean((rel - out["cos_model"]) ** 2)))
    rms_one = float(np.sqrt(np.mean((rel - 1.0) ** 2)))
    out.update(
        relative=rel,
        rms_to_cos=rms_cos,
        rms_to_one=rms_one,
        nearer="cos" if rms_cos < rms_one else "one",
    )
    return out


def straightness(traj: Trajectory) -> np.ndarray:
    """Curvature of each saccade's 2-D path: the largest distance of (r_y, r_z)(t) from the
    straight line through its start and end point, over the amplitude (0 = straight; an L-shaped
    oblique path, one component first, reaches about 0.35-0.5). Axis*angle; ``(N,)``."""
    p = traj.rotvec[..., 1:3]
    chord = p[:, -1] - p[:, 0]
    amp = np.linalg.norm(chord, axis=-1)
    unit = chord / np.maximum(amp, 1e-12)[:, None]
    rel = p - p[:, :1]
    cross = rel[..., 0] * unit[:, None, 1] - rel[..., 1] * unit[:, None, 0]
    return np.where(amp > 0, np.abs(cross).max(axis=-1) / np.maximum(amp, 1e-12), np.nan)


# ---------------------------------------------------------------------------------------
# One human-likeness score
# ---------------------------------------------------------------------------------------

#: Accuracy criterion of the score (deg): the paper's full-reward accuracy (Table I), the same
#: for every reward so that scores of different weights compare.
SCORE_ACCURACY_LIMIT_DEG = PAPER_TABLE1["full"]["accuracy_error_deg"]
#: Overshoot criterion of the score (%): the report's tolerance (no published human band).
SCORE_OVERSHOOT_LIMIT_PCT = 0.5
#: The term of a property that could not be measured (a failed fit): one band width outside.
SCORE_NA_TERM = 1.0

#: The score's terms: name -> (key path in table1.json, band). Cross-coupling is the ratio
#: rms_to_cos / rms_to_one of :func:`cross_coupling` with the band (0, 1]: nearer to
#: cos(direction) than to independent components.
SCORE_TERMS: dict[str, tuple[tuple[str, ...], tuple[float, float]]] = {
    "vmax_deg_s": (("main_sequence", "vmax"), HUMAN_BAND["vmax_deg_s"]),
    "c_deg": (("main_sequence", "c"), HUMAN_BAND["c_deg"]),
    "d0_ms": (("duration", "d0_ms"), HUMAN_BAND["d0_ms"]),
    "d_ms_per_deg": (("duration", "d_ms_per_deg"), HUMAN_BAND["d_ms_per_deg"]),
    "skewness_small": (("skewness", "mean_small"), HUMAN_BAND["skewness_small"]),
    "skewness_large": (("skewness", "mean_large"), HUMAN_BAND["skewness_large"]),
    "cross_coupling": (("cross_coupling", "rms_ratio"), (0.0, 1.0)),
    "listing_thickness_deg": (("listing_fit_sd_deg",), HUMAN_BAND["listing_sd_deg"]),
    "transient_torsion_deg": (("transient_torsion", "p95_deg"),
                              HUMAN_BAND["transient_torsion_deg"]),
    "accuracy_error_deg": (("accuracy_error_deg",), (0.0, SCORE_ACCURACY_LIMIT_DEG)),
    "overshoot_pct": (("overshoot_pct",), (0.0, SCORE_OVERSHOOT_LIMIT_PCT)),
}


def band_distance(value, low: float, high: float) -> float:
    """Normalised distance outside ``[low, high]``: ``max(low - x, x - high, 0) / w``.

    ``w = high - low`` for a two-sided band and ``high`` for a one-sided one (``low <= 0``);
    0 inside the band, 1 one band width (or one limit) outside; :data:`SCORE_NA_TERM` for
    None / NaN.
    """
    if value is None or not np.isfinite(float(value)):
        return SCORE_NA_TERM
    x = float(value)
    width = high - low if low > 0 else high
    return max(low - x, x - high, 0.0) / width


def _lookup(d, path):
    for key in path:
        if not isinstance(d, dict):
            return None
        d = d.get(key)
    return d


def human_likeness(figures: dict, cross_coupling_fit: dict | None = None) -> dict:
    """The human-likeness score ``S = sum_i max(lo_i - x_i, x_i - hi_i, 0) / w_i``.

    One term per property of :data:`SCORE_TERMS` (:func:`band_distance`): main sequence
    Vmax and C, duration D0 and slope d, skewness of small and of large saccades,
    cross-coupling, Listing's plane thickness, transient torsion, accuracy and overshoot.
    ``S = 0`` when every property lies inside its band. ``figures``: one test set's figures as
    in ``table1.json`` (the standard set: ``main_sequence``, ``duration``, ...);
    ``cross_coupling_fit``: :func:`cross_coupling`'s result (else ``figures["cross_coupling"]``).
    Returns ``score``, ``terms``, ``values``, ``bands``, ``n_outside``, ``n_na``.
    """
    cc = cross_coupling_fit if cross_coupling_fit is not None else figures.get("cross_coupling")
    ratio = None
    if isinstance(cc, dict) and cc.get("rms_to_cos") is not None and cc.get("rms_to_one"):
        ratio = float(cc["rms_to_cos"]) / float(cc["rms_to_one"])
    source = {**figures, "cross_coupling": {"rms_ratio": ratio}}
    values, terms = {}, {}
    for name, (path, (lo, hi)) in SCORE_TERMS.items():
        v = _lookup(source, path)
        values[name] = None if v is None or not np.isfinite(float(v)) else float(v)
        terms[name] = band_distance(v, lo, hi)
    return {
        "score": float(sum(terms.values())),
        "terms": terms,
        "values": values,
        "bands": {name: list(band) for name, (_, band) in SCORE_TERMS.items()},
        "n_outside": int(sum(1 for n, t in terms.items() if t > 0 and values[n] is not None)),
        "n_na": int(sum(1 for v in values.values() if v is None)),
    }


def motor_pairing(du_deg: np.ndarray, motors: tuple[str, ...],
                  pairs: tuple[tuple[str, str], ...] = ()) -> dict:
    """Do agonist-antagonist pairs emerge? Correlations of the motors' changes across saccades.

    ``du_deg`` (N, M): each saccade's change of each motor's final angle (end - start, deg);
    reciprocal innervation shows as a strongly negative correlation between a muscle's change
    and its antagonist's. Returns the (M, M) Pearson matrix ``r`` (NaN for a motor that never
    changes), ``pairs``: r of each named pair (e.g. eye6's nominal MR-LR, SR-IR, SO-IO), and for
    each motor the partner it anti-correlates with most (``strongest_partner``).
    """
    du = np.asarray(du_deg, dtype=float)
    ok = np.all(np.isfinite(du), axis=1)
    du = du[ok]
    m = du.shape[1]
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.corrcoef(du, rowvar=False) if len(du) > 2 else np.full((m, m), np.nan)
    r = np.atleast_2d(r)
    index = {name: i for i, name in enumerate(motors)}
    partner = {}
    for i, name in enumerate(motors):
        row = np.where(np.arange(m) == i, np.inf, r[i])
        j = int(np.nanargmin(row)) if np.any(np.isfinite(row) & (np.arange(m) != i)) else -1
        partner[name] = {"motor": motors[j] if j >= 0 else None,
                         "r": float(r[i, j]) if j >= 0 else float("nan")}
    return {
        "motors": list(motors),
        "n_saccades": int(len(du)),
        "r": r.tolist(),
        "pairs": {f"{a}-{b}": float(r[index[a], index[b]]) for a, b in pairs},
        "strongest_partner": partner,
    }
