"""A policy -> the test sets of REFERENCE.md -> table1.json, Figs. 7-12 and report.md.

:func:`evaluate_policy` takes a policy callable (obs -> action) and a task; a training run's
checkpoint is evaluated by ``python -m agents.evaluate run_dir=PATH`` (``make report``,
:func:`agents.evaluate.evaluate_run`, also called at the end of training).

Test sets (fixed seeds, :mod:`eyesim.testsets`):

* the standard chained set: ``n_chained`` saccades in one chain from primary position, goals
  drawn like the training goals -> the paper's Table I row, Listing's plane, main sequence,
  duration and skewness against amplitude (Figs. 9 right, 12);
* the milder chained set (5-30 deg saccades within +-30 deg): the same figures, reported beside
  the standard ones, since torsion depends on the goal distribution;
* from primary position: the Fig. 7 goals at the training snapshots (Figs. 7 and 10), the
  Fig. 8 goals with pulse-step against step-only commands (the same D and k, the direct path
  p(t) of eq. 2 removed), the Fig. 9 oblique set (velocity profiles) and the Fig. 11 set
  (component cross-coupling).

Orientation angles are axis * angle degrees unless a name says ``er`` (Euler-Rodrigues
"degrees", tan(theta/2) n times 180/pi; the unit the paper's Table I torsion is held against).
In ``table1.json`` a figure that could not be computed (NaN) is ``null``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from eyesim import analysis, metrics, pulse, testsets
from eyesim.analysis import HUMAN_BAND, PAPER_TABLE1
from eyesim.env import SaccadeResult, SaccadeTask
from eyesim.jsonio import jsonable, write_json

Policy = Callable[[np.ndarray], np.ndarray]

#: Unit of the energy cost (eq. 9, reference code): integrated squared motor velocity.
ENERGY_UNIT = "deg^2/s"
FIGURES = (
    "fig7_training.png",
    "fig8_pulse_vs_step.png",
    "fig9_main_sequence.png",
    "fig10_trajectories.png",
    "fig11_cross_coupling.png",
    "fig12_listing.png",
)
OUTPUTS = ("table1.json", *FIGURES, "report.md")


# ------------------------------------------------------------------------------ helpers
def _num(x) -> float:
    """A float, NaN for None."""
    return float("nan") if x is None else float(x)


def _fmt(x, digits: int = 2) -> str:
    """Number for the report; ``n/a`` for None or NaN."""
    if x is None or (isinstance(x, (float, np.floating)) and not np.isfinite(x)):
        return "n/a"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return f"{float(x):.{digits}f}"


def _band_text(band: tuple[float, float], unit: str, digits: int = 2) -> str:
    lo, hi = band
    if lo <= 0:
        return f"<= {hi:.{digits}f} {unit}".rstrip()
    return f"{lo:.{digits}f}-{hi:.{digits}f} {unit}".rstrip()


def step_only_commands(task: SaccadeTask, u0_deg, B, D_deg, k) -> np.ndarray:
    """Fig. 8's "step only" command (rad): eq. 2 without its direct path, u0 + k int p.

    That is the pulse-step of eq. 4 minus the pulse p(t) of eq. 3, with the same D and k,
    so it still ends at ``D``; parameters (N, M) in the motor order, result (N, T+1, M).
    """
    p = task.pulses(u0_deg, B, D_deg, k)
    return task.commands(u0_deg, B, D_deg, k) - np.radians(p)


def rise_time(t: np.ndarray, v: np.ndarray, fraction: float = 0.9) -> np.ndarray:
    """First time the displacement |v(t) - v(0)| reaches ``fraction`` of its final value (s).

    ``v`` (N, T+1, 3) orientation traces; NaN for saccades that do not move.
    """
    a = metrics.displacement(v)
    a_f = a[:, -1:]
    reached = a >= fraction * a_f
    idx = np.argmax(reached, axis=1)
    return np.where(a_f[:, 0] > 0, np.asarray(t)[idx], np.nan)


# ----------------------------------------------------------------------------- test sets
def _describe_set(res: SaccadeResult, states: np.ndarray, task: SaccadeTask, nominal: str,
                  seed: int) -> dict:
    """The goal distribution of a chained set: the rule it was drawn by and what came out."""
    start = testsets.start_rotvec_deg(states, task)[:, 1:3]
    dist = np.hypot(*(res.goal_deg - start).T)
    return {
        "rule": nominal,
        "seed": int(seed),
        "n_saccades": int(len(dist)),
        "goal_distance_deg": {"min": float(np.min(dist)), "median": float(np.median(dist)),
                              "max": float(np.max(dist))},
        "goal_max_abs_deg": {"r_y": float(np.max(np.abs(res.goal_deg[:, 0]))),
                             "r_z": float(np.max(np.abs(res.goal_deg[:, 1])))},
        "n_returns_to_primary": int(np.count_nonzero(np.all(states[1:, :3] == 0, axis=1))),
    }


def _set_figures(res: SaccadeResult, threshold_deg_s: float, skew_small_max_deg: float,
                 skew_large_min_deg: float) -> tuple[dict, dict]:
    """Table I row and the main-sequence, duration, skewness and torsion fits of one set.

    Returns (figures for JSON, per-saccade arrays for plotting); diverged saccades are left
    out of the fits (``table1_row`` counts them).
    """
    traj, met = res.trajectory, res.metrics
    row = analysis.table1_row(met["accuracy_error_deg"], met["settling_time_s"],
                              met["overshoot_pct"], res.costs["energy"], traj)
    row["energy_unit"] = ENERGY_UNIT
    keep = ~np.asarray(res.diverged, bool)
    row["movement_duration_s"] = analysis._nanmean(met["movement_duration_s"][keep])
    sub = traj[keep]
    amp = met["amplitude_deg"][keep]
    peak = met["peak_velocity_deg_s"][keep]
    track = met["peak_track_velocity_deg_s"][keep]
    speed = sub.speed_deg
    dur = analysis.velocity_threshold_duration(sub.t, speed, threshold_deg_s)
    skew = analysis.skewness(sub.t, speed, threshold_deg_s)
    trans = analysis.transient_torsion(sub)
    row.update(
        main_sequence=analysis.fit_main_sequence(amp, peak),
        main_sequence_track=analysis.fit_main_sequence(amp, track),
        duration=analysis.fit_duration(amp, dur),
        skewness=analysis.fit_skewness(amp, skew, small_max_deg=skew_small_max_deg,
                                       large_min_deg=skew_large_min_deg),
        transient_torsion={
            "mean_deg": float(np.mean(trans["deg"])) if trans["deg"].size else float("nan"),
            "p95_deg": float(np.percentile(trans["deg"], 95)) if trans["deg"].size
            else float("nan"),
            "max_deg": float(np.max(trans["deg"])) if trans["deg"].size else float("nan"),
            "mean_er_deg": float(np.mean(trans["er_deg"])) if trans["er_deg"].size
            else float("nan"),
        },
        listing_plane={
            "all_deg": analysis.listing_plane(sub, "rotvec", "all"),
            "endpoints_deg": analysis.listing_plane(sub, "rotvec", "endpoints"),
            "all_er_deg": analysis.listing_plane(sub, "er", "all"),
        },
    )
    arrays = {"amplitude_deg": amp, "peak_velocity_deg_s": peak, "duration_s": dur,
              "skewness": skew, "traj": sub}
    return row, arrays


def _verdicts(fig: dict, accuracy_limit_deg: float, overshoot_limit_pct: float) -> dict:
    """Inside / outside / n/a for every property of one set that has a band."""
    ms, du, sk, tt = fig["main_sequence"], fig["duration"], fig["skewness"], \
        fig["transient_torsion"]
    sd_band = HUMAN_BAND["listing_sd_deg"]
    slope = sk["slope_per_deg"]
    return {
        "accuracy_error_deg": analysis.verdict(fig["accuracy_error_deg"], 0.0, accuracy_limit_deg),
        "overshoot_pct": analysis.verdict(fig["overshoot_pct"], 0.0, overshoot_limit_pct),
        "listing_sd_deg": analysis.verdict(fig["listing_sd_deg"], *sd_band),
        "listing_fit_sd_deg": analysis.verdict(fig["listing_fit_sd_deg"], *sd_band),
        "listing_endpoint_sd_deg": analysis.verdict(fig["listing_endpoint_sd_deg"], *sd_band),
        "transient_torsion_p95_deg": analysis.verdict(tt["p95_deg"],
                                                      *HUMAN_BAND["transient_torsion_deg"]),
        "vmax_deg_s": analysis.verdict(ms["vmax"], *HUMAN_BAND["vmax_deg_s"]),
        "c_deg": analysis.verdict(ms["c"], *HUMAN_BAND["c_deg"]),
        "saturation_ratio": analysis.verdict(ms["saturation_ratio"],
                                             *HUMAN_BAND["saturation_ratio"]),
        "d0_ms": analysis.verdict(du["d0_ms"], *HUMAN_BAND["d0_ms"]),
        "d_ms_per_deg": analysis.verdict(du["d_ms_per_deg"], *HUMAN_BAND["d_ms_per_deg"]),
        "skewness_small": analysis.verdict(sk["mean_small"], *HUMAN_BAND["skewness_small"]),
        "skewness_large": analysis.verdict(sk["mean_large"], *HUMAN_BAND["skewness_large"]),
        "skewness_slope": analysis.verdict(slope, -np.inf, 0.0) if np.isfinite(_num(slope))
        else "n/a",
    }


def _from_primary_runs(policy: Policy, task: SaccadeTask, snapshots):
    """Figs. 7-11 sets from primary position (see the module doc)."""
    stages = [(label, testsets.from_primary(p, task, testsets.FIG7_GOALS)[0])
              for label, p in snapshots]
    fig8, _ = testsets.from_primary(policy, task, testsets.FIG8_GOALS)
    prm = fig8.params
    u0 = np.zeros_like(prm["D"])
    u_step = step_only_commands(task, u0, prm["B"], prm["D"], prm["k"])
    n = len(u_step)
    step_traj = task.rollout.simulate(u_step, np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))
    fig9, _ = testsets.from_primary(policy, task, testsets.fig9_goals())
    fig11, _ = testsets.from_primary(policy, task, testsets.fig11_goals())
    return stages, fig8, step_traj, fig9, fig11


# ------------------------------------------------------------------------------- figures
def _figure(nrows: int, ncols: int, size: tuple[float, float]):
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _stage_colors(n: int):
    cmap = colormaps["viridis"]
    return [cmap(x) for x in np.linspace(0.0, 0.9, max(n, 1))]


def _plot_fig7(stages, t_ms):
    goals = np.asarray(testsets.FIG7_GOALS)
    fig, ax = _figure(2, len(goals), (4.0 * len(goals), 6.0))
    colors = _stage_colors(len(stages))
    for (label, res), c in zip(stages, colors, strict=True):
        rv = res.trajectory.rotvec_deg
        for j in range(len(goals)):
            ax[0, j].plot(t_ms, rv[j, :, 2], color=c, label=label)
            ax[1, j].plot(t_ms, rv[j, :, 1], color=c, label=label)
    for j, (gy, gz) in enumerate(goals):
        for i, (g, name) in enumerate(((gz, "r_z (deg, + left)"), (gy, "r_y (deg, + down)"))):
            ax[i, j].axhline(g, color="k", ls="--", lw=1, label="goal")
            ax[i, j].set_ylabel(name)
            ax[i, j].set_xlabel("time (ms)")
        ax[0, j].set_title(f"goal (r_y, r_z) = ({gy:g}, {gz:g}) deg")
    ax[0, -1].legend(title="training stage", fontsize=8)
    fig.suptitle("Fig. 7: responses to the Fig. 7 goals during training (axis*angle)")
    return fig


def _plot_fig8(res: SaccadeResult, step_traj, t_ms):
    fig, ax = _figure(1, 2, (11.0, 4.5))
    colors = _stage_colors(len(res.goal_deg))
    full = metrics.displacement(res.trajectory.rotvec_deg)
    step = metrics.displacement(step_traj.rotvec_deg)
    for i, (g, c) in enumerate(zip(res.goal_deg, colors, strict=True)):
        amp = float(np.hypot(*g))
        ax[0, 0].plot(t_ms, full[i], color=c, label=f"goal amplitude {amp:.1f} deg")
        ax[0, 0].plot(t_ms, step[i], color=c, ls="--")
        ax[0, 0].axhline(amp, color=c, ls=":", lw=1)
    ax[0, 0].set_xlabel("time (ms)")
    ax[0, 0].set_ylabel("amplitude |r(t) - r(0)| (deg)")
    ax[0, 0].set_title("solid: pulse-step, dashed: step only (direct path 0), dotted: goal")
    ax[0, 0].legend(fontsize=7)
    last = len(res.goal_deg) - 1
    motor_colors = ("tab:purple", "tab:orange", "tab:cyan")
    for m, (name, c) in enumerate(zip(("H", "R", "L"), motor_colors, strict=True)):
        ax[0, 1].plot(t_ms, res.trajectory.u_deg[last, :, m], color=c, label=f"u_{name}")
        ax[0, 1].plot(t_ms, step_traj.u_deg[last, :, m], color=c, ls="--",
                      label=f"u_{name} step only")
    ax[0, 1].set_xlabel("time (ms)")
    ax[0, 1].set_ylabel("motor angle (deg)")
    ax[0, 1].set_title(f"commands for goal {tuple(float(x) for x in res.goal_deg[last])} deg")
    ax[0, 1].legend(fontsize=7, ncols=2)
    fig.suptitle("Fig. 8: pulse-step (solid) against step-only (dashed) responses")
    return fig


def _plot_fig9(oblique: SaccadeResult, sets: dict, fits: dict, window_s: float):
    fig, ax = _figure(1, 2, (12.0, 4.8))
    tr = oblique.trajectory
    win = tr.t <= window_s
    speed = np.degrees(metrics.track_velocity(tr.t, tr.quat))
    colors = _stage_colors(tr.n)
    for i, c in enumerate(colors):
        amp = float(np.hypot(*oblique.goal_deg[i]))
        ax[0, 0].plot(1e3 * tr.t[win], speed[i, win], color=c, label=f"{amp:.0f} deg")
    ax[0, 0].set_xlabel("time (ms)")
    ax[0, 0].set_ylabel("track velocity (deg/s)")
    ax[0, 0].set_title("oblique saccades from primary, direction 45 deg")
    ax[0, 0].legend(title="amplitude", fontsize=8)

    a_max = max([float(np.nanmax(s["amplitude_deg"])) for s in sets.values()
                 if s["amplitude_deg"].size] + [1.0])
    a = np.linspace(0.0, 1.05 * a_max, 200)
    (lo_v, hi_v), (lo_c, hi_c) = HUMAN_BAND["vmax_deg_s"], HUMAN_BAND["c_deg"]
    ax[0, 1].fill_between(a, analysis.main_sequence(a, lo_v, hi_c),
                          analysis.main_sequence(a, hi_v, lo_c), color="0.85",
                          label=f"human band (Vmax {lo_v:.0f}-{hi_v:.0f} deg/s, "
                                f"C {lo_c:.0f}-{hi_c:.0f} deg)")
    marks = {"standard": ("tab:blue", "o"), "mild": ("tab:orange", "^")}
    for name, s in sets.items():
        c, mk = marks.get(name, ("tab:gray", "s"))
        ax[0, 1].scatter(s["amplitude_deg"], s["peak_velocity_deg_s"], s=6, color=c, marker=mk,
                         alpha=0.5, label=f"{name} chained set")
        fit = fits[name]
        if np.isfinite(_num(fit["vmax"])):
            ax[0, 1].plot(a, analysis.main_sequence(a, fit["vmax"], fit["c"]), color=c,
                          label=f"fit: Vmax {fit['vmax']:.0f} deg/s, C {fit['c']:.1f} deg")
    std = fits.get("standard", {})
    if np.isfinite(_num(std.get("vmax"))):
        ax[0, 1].plot(a, std["vmax"] / std["c"] * a, color="k", ls="--", lw=1,
                      label="linear law (initial slope)")
    top = max([float(np.nanmax(s["peak_velocity_deg_s"])) for s in sets.values()
               if s["peak_velocity_deg_s"].size] + [HUMAN_BAND["vmax_deg_s"][1]])
    ax[0, 1].set_ylim(0.0, 1.1 * top)
    ax[0, 1].set_xlabel("amplitude (deg)")
    ax[0, 1].set_ylabel("peak eye velocity |w| (deg/s)")
    ax[0, 1].set_title("main sequence V = Vmax (1 - exp(-A / C))")
    ax[0, 1].legend(fontsize=7)
    fig.suptitle("Fig. 9: velocity profiles and main sequence")
    return fig


def _plot_fig10(stages):
    fig, ax = _figure(1, 2, (11.0, 4.8))
    colors = _stage_colors(len(stages))
    goals = np.asarray(testsets.FIG7_GOALS)
    for (label, res), c in zip(stages, colors, strict=True):
        rv = res.trajectory.rotvec_deg
        for j in range(rv.shape[0]):
            lab = label if j == 0 else None
            ax[0, 0].plot(rv[j, :, 2], rv[j, :, 1], color=c, label=lab)
            ax[0, 1].plot(rv[j, :, 2], rv[j, :, 0], color=c, label=lab)
    ax[0, 0].scatter(goals[:, 1], goals[:, 0], marker="x", color="k", label="goals", zorder=3)
    ax[0, 0].set_aspect("equal", adjustable="datalim")
    ax[0, 0].set_xlabel("r_z (deg, + left)")
    ax[0, 0].set_ylabel("r_y (deg, + down)")
    ax[0, 0].set_title("front view (r_y, r_z)")
    ax[0, 0].legend(title="training stage", fontsize=8)
    ax[0, 1].axhline(0.0, color="k", lw=0.8)
    ax[0, 1].set_xlabel("r_z (deg, + left)")
    ax[0, 1].set_ylabel("r_x torsion (deg)")
    ax[0, 1].set_title("torsion (r_x, r_z)")
    fig.suptitle("Fig. 10: oblique saccades from primary position (axis*angle)")
    return fig


def _plot_fig11(res: SaccadeResult, cc: dict, window_s: float):
    fig, ax = _figure(1, 3, (15.0, 4.5))
    tr = res.trajectory
    win = tr.t <= window_s
    rate = np.gradient(tr.rotvec_deg, tr.t, axis=1)
    vert = res.goal_deg[:, 0]
    cmap = colormaps["coolwarm"]
    span = max(float(np.max(np.abs(vert))), 1e-9)
    for i in range(tr.n):
        c = cmap(0.5 + 0.5 * vert[i] / span)
        ax[0, 0].plot(1e3 * tr.t[win], rate[i, win, 2], color=c, label=f"{vert[i]:+.0f}")
        ax[0, 1].plot(1e3 * tr.t[win], rate[i, win, 1], color=c)
    ax[0, 0].set_title("horizontal component d r_z/dt")
    ax[0, 1].set_title("vertical component d r_y/dt")
    for j in (0, 1):
        ax[0, j].set_xlabel("time (ms)")
        ax[0, j].set_ylabel("component velocity (deg/s)")
    ax[0, 0].legend(title="vertical goal (deg)", fontsize=6, ncols=2)
    ax[0, 2].plot(cc["vertical_deg"], cc["relative"], "o-", color="tab:blue",
                  label="model (relative to the horizontal saccade)")
    ax[0, 2].plot(cc["vertical_deg"], cc["cos_model"], ":", color="k",
                  label="cos(direction): straight saccades")
    ax[0, 2].plot(cc["vertical_deg"], cc["independent_model"], "--", color="tab:red",
                  label="1: independent components")
    ax[0, 2].set_xlabel("vertical component of the goal (deg, + down)")
    ax[0, 2].set_ylabel("relative horizontal peak velocity")
    ax[0, 2].set_title(f"nearer to: {cc['nearer']}")
    ax[0, 2].set_ylim(bottom=0.0)
    ax[0, 2].legend(fontsize=7)
    fig.suptitle("Fig. 11: cross-coupling, 20 deg leftward component, vertical -30..+30 deg")
    return fig


def _plot_fig12(traj, row: dict, stride: int, description: str):
    fig, ax = _figure(1, 3, (15.0, 4.8))
    rv = traj.rotvec_deg[:, ::stride]
    views = ((2, 1, "r_z (deg, + left)", "r_y (deg, + down)", "front view"),
             (2, 0, "r_z (deg, + left)", "r_x torsion (deg)", "side view (horizontal)"),
             (1, 0, "r_y (deg, + down)", "r_x torsion (deg)", "top view (vertical)"))
    plane = row["listing_plane"]["all_deg"]
    for k, (xi, yi, xl, yl, title) in enumerate(views):
        a = ax[0, k]
        a.add_collection(LineCollection(rv[..., [xi, yi]], colors="tab:blue", linewidths=0.3,
                                        alpha=0.4))
        ends = traj.rotvec_deg[:, -1]
        a.scatter(ends[:, xi], ends[:, yi], s=4, color="k", label="endpoints", zorder=3)
        a.autoscale_view()
        a.set_xlabel(xl)
        a.set_ylabel(yl)
        a.set_title(title)
        if yi == 0 and np.isfinite(_num(plane["a0"])):
            x = np.linspace(*a.get_xlim(), 50)
            slope = plane["a2"] if xi == 2 else plane["a1"]
            a.plot(x, plane["a0"] + slope * x, color="tab:red", lw=1, label="fitted plane")
            a.axhline(0.0, color="k", lw=0.8, ls=":", label="r_x = 0")
            a.legend(fontsize=7)
    fig.suptitle(
        f"Fig. 12: Listing's plane, {row['n_saccades']} chained saccades ({description}); "
        f"SD of r_x {_fmt(row['listing_sd_deg'])} deg axis*angle = "
        f"{_fmt(row['listing_sd_er_deg'])} Euler-Rodrigues", fontsize=10)
    return fig


# -------------------------------------------------------------------------------- report
def _report(out: dict, limits: dict, title: str, notes: Sequence[str]) -> str:
    std, mild = out, out.get("mild")
    v_std, v_mild = out["verdicts"]["standard"], out["verdicts"].get("mild", {})
    label = out["weights_label"]
    paper = PAPER_TABLE1[label]
    m = mild or {}

    def get(d, *keys):
        for k in keys:
            if not isinstance(d, dict):
                return None
            d = d.get(k)
        return d

    def row(name, keys, paper_v, band, vkey, digits=2):
        vs = v_std.get(vkey, "not judged") if vkey else "not judged"
        vm = v_mild.get(vkey, "not judged") if vkey and mild else "not judged"
        if not mild:
            vm = "n/a"
        return (f"| {name} | {_fmt(get(std, *keys), digits)} | {_fmt(get(m, *keys), digits)} "
                f"| {paper_v} | {band} | {vs} | {vm} |")

    head = ("| property | standard set | milder set | paper | human band / criterion "
            "| verdict (standard) | verdict (milder) |\n|---|---|---|---|---|---|---|")
    sd_band = _band_text(HUMAN_BAND["listing_sd_deg"], "deg axis*angle")
    tt_band = _band_text(HUMAN_BAND["transient_torsion_deg"], "deg axis*angle")
    acc = limits["accuracy_limit_deg"]
    lines = [f"# {title}", ""]
    lines += [f"- {n}" for n in notes]
    lines += [
        f"- Reward weights: **{label}** (paper column: Table I row `{label}`).",
        "- Verdicts: **inside** = the measured figure lies in the band or meets the criterion, "
        "**outside** = it does not, **n/a** = it could not be measured, **not judged** = "
        "there is no band to hold it against.",
        "- Angles are axis*angle degrees unless marked ER (Euler-Rodrigues tan(theta/2) n in "
        "degrees, about half the axis*angle value).",
        "",
        "## Test sets",
        "",
    ]
    for key, name in (("standard", "standard"), ("mild", "milder")):
        d = out["test_sets"].get(key)
        if d is None:
            lines.append(f"- {name} set: not run")
            continue
        gd = d["goal_distance_deg"]
        lines.append(
            f"- {name} set: {d['n_saccades']} chained saccades, seed {d['seed']}; {d['rule']}. "
            f"Measured goal distances from the start: {gd['min']:.1f}-{gd['max']:.1f} deg "
            f"(median {gd['median']:.1f}); goals within |r_y| <= "
            f"{d['goal_max_abs_deg']['r_y']:.1f}, |r_z| <= {d['goal_max_abs_deg']['r_z']:.1f} "
            f"deg; {d['n_returns_to_primary']} returns to primary.")
    lines += [
        "- Figs. 7-11 sets start from primary position: Fig. 7/10 goals "
        f"{testsets.FIG7_GOALS}, Fig. 8 goals {testsets.FIG8_GOALS} (r_y, r_z deg), Fig. 9 "
        "oblique 45 deg saccades of 5-30 deg, Fig. 11 a 20 deg leftward component with "
        "vertical components -30..+30 deg.",
        "",
        "## Table I",
        "",
        head,
        row("accuracy error (deg)", ["accuracy_error_deg"], _fmt(paper["accuracy_error_deg"]),
            f"<= {acc:.2f} deg (the paper's value; no human figure)", "accuracy_error_deg"),
        row("95% settling time (s)", ["settling_time_s"], _fmt(paper["settling_time_s"]),
            "none (95% settling is not the human duration measure)", None),
        row(f"movement duration (s), eye speed above {_fmt(limits['movement_threshold_deg_s'], 0)}"
            " deg/s, first onset to last offset", ["movement_duration_s"], "-",
            "none (the D = D0 + d A fit below is held against the human band)", None, 3),
        row("mean r_x, fixed plane r_x = 0 (ER deg)", ["listing_mean_er_deg"],
            _fmt(paper["listing_mean_deg"]), "none", None),
        row("mean r_x, fixed plane r_x = 0 (deg)", ["listing_mean_deg"], "-", "none", None),
        row("SD of r_x (ER deg; held against the paper)", ["listing_sd_er_deg"],
            _fmt(paper["listing_sd_deg"]), "see the axis*angle row", None),
        row("SD of r_x (deg)", ["listing_sd_deg"],
            f"{_fmt(paper['listing_sd_deg'])} ER", sd_band, "listing_sd_deg"),
        row("SD about the fitted plane, all samples (deg)", ["listing_fit_sd_deg"], "-",
            sd_band, "listing_fit_sd_deg"),
        row("SD about the fitted plane, all samples (ER deg)", ["listing_fit_sd_er_deg"], "-",
            "none", None),
        row("SD about the fitted plane, endpoints (deg)", ["listing_endpoint_sd_deg"], "-",
            sd_band, "listing_endpoint_sd_deg"),
        row("transient torsion, 95th percentile of the per-saccade peak (deg)",
            ["transient_torsion", "p95_deg"], "within 2 deg (Fig. 10)", tt_band,
            "transient_torsion_p95_deg"),
        row("overshoot (%)", ["overshoot_pct"], _fmt(paper["overshoot_pct"], 1),
            f"<= {limits['overshoot_limit_pct']:g} % (this project's tolerance, not a "
            "published human figure)", "overshoot_pct"),
        row(f"energy ({ENERGY_UNIT})", ["energy"], f"{_fmt(paper['energy'], 0)} (the paper's "
            "kJ kg^-1 m^-2, not comparable)", "none", None, 1),
        row("saccades used", ["n_saccades"], "1000", "-", None),
        row("diverged simulations", ["n_diverged"], "-", "-", None),
        "",
        "The paper's Listing's-plane columns are compared in Euler-Rodrigues units "
        "(REFERENCE.md: the paper plots tan(theta/2) n in degrees); the human band is the "
        "SD of torsion in axis*angle degrees.",
        "",
        "## Main sequence, V = Vmax (1 - exp(-A / C)), peak eye speed |w|",
        "",
        head,
        row("Vmax (deg/s)", ["main_sequence", "vmax"], "saturating (Fig. 9)",
            _band_text(HUMAN_BAND["vmax_deg_s"], "deg/s", 0), "vmax_deg_s", 0),
        row("C (deg)", ["main_sequence", "c"], "-", _band_text(HUMAN_BAND["c_deg"], "deg", 0),
            "c_deg", 1),
        row("saturation V(40) / V(10)", ["main_sequence", "saturation_ratio"], "-",
            _band_text(HUMAN_BAND["saturation_ratio"], "(a linear law gives 4)", 1),
            "saturation_ratio"),
        row("R^2 of the fit", ["main_sequence", "r2"], "-", "-", None),
        row("Vmax of peak track velocity (deg/s)", ["main_sequence_track", "vmax"], "-", "-",
            None, 0),
        "",
        f"## Duration, D = D0 + d A (velocity threshold {limits['threshold_deg_s']:g} deg/s)",
        "",
        head,
        row("D0 (ms)", ["duration", "d0_ms"], "-", _band_text(HUMAN_BAND["d0_ms"], "ms", 0),
            "d0_ms", 1),
        row("d (ms/deg)", ["duration", "d_ms_per_deg"], "-",
            _band_text(HUMAN_BAND["d_ms_per_deg"], "ms/deg", 1), "d_ms_per_deg"),
        row("R^2 of the fit", ["duration", "r2"], "-", "-", None),
        "",
        "## Skewness (acceleration time / duration)",
        "",
        head,
        row(f"mean, A <= {limits['skew_small_max_deg']:g} deg", ["skewness", "mean_small"], "-",
            _band_text(HUMAN_BAND["skewness_small"], "(about 0.45)"), "skewness_small"),
        row("saccades in that bin", ["skewness", "n_small"], "-", "-", None),
        row(f"mean, A >= {limits['skew_large_min_deg']:g} deg", ["skewness", "mean_large"], "-",
            _band_text(HUMAN_BAND["skewness_large"], "(about 0.20)"), "skewness_large"),
        row("saccades in that bin", ["skewness", "n_large"], "-", "-", None),
        row("slope (1/deg)", ["skewness", "slope_per_deg"], "-", "< 0 (falls with amplitude)",
            "skewness_slope", 4),
        "",
        "The +-0.05 skewness bands are this project's tolerance around Collewijn's figures.",
        "",
    ]
    hl = out["human_likeness"]
    lines += [
        "## Human-likeness score",
        "",
        f"**S = {_fmt(hl['score'], 3)}** (standard set; 0 = every property inside its band; "
        f"{hl['n_outside']} outside, {hl['n_na']} not measured). Each term is the distance "
        "outside the band divided by the band width (by the limit for a one-sided band); a "
        f"property that could not be measured counts {analysis.SCORE_NA_TERM:g} (README).",
        "",
        "| property | value | band | term |",
        "|---|---|---|---|",
    ]
    for name, term in hl["terms"].items():
        lo, hi = hl["bands"][name]
        band = f"<= {hi:g}" if lo <= 0 else f"{lo:g}-{hi:g}"
        lines.append(f"| {name} | {_fmt(hl['values'][name], 3)} | {band} | {_fmt(term, 3)} |")
    lines.append("")
    cc = out["cross_coupling"]
    lines += [
        "## Cross-coupling (Fig. 11)",
        "",
        "| property | measured | paper | human band / criterion | verdict |",
        "|---|---|---|---|---|",
        f"| RMS distance to cos(direction) | {_fmt(cc['rms_to_cos'], 3)} | close to cos | - "
        "| - |",
        f"| RMS distance to 1 (independent components) | {_fmt(cc['rms_to_one'], 3)} | far "
        "from 1 | - | - |",
        f"| nearer model | {cc['nearer']} | cos | nearer to cos than to 1 (component "
        f"stretching, Smit et al. 1990) | {out['verdicts']['cross_coupling']} |",
        "",
        "## Pulse-step against step only (Fig. 8)",
        "",
        "| goal (r_y, r_z) deg | 95% settling, pulse-step (s) | 95% settling, step only (s) "
        "| 90% rise, pulse-step (s) | 90% rise, step only (s) |",
        "|---|---|---|---|---|",
    ]
    ps = out["pulse_vs_step"]
    for i, g in enumerate(ps["goals_deg"]):
        lines.append(
            f"| ({g[0]:g}, {g[1]:g}) | {_fmt(ps['settling_time_s']['pulse_step'][i], 3)} | "
            f"{_fmt(ps['settling_time_s']['step_only'][i], 3)} | "
            f"{_fmt(ps['rise_time_s']['pulse_step'][i], 3)} | "
            f"{_fmt(ps['rise_time_s']['step_only'][i], 3)} |")
    lines += ["", "## Files", ""]
    lines += [f"- `{f}`" for f in out["files"]]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ evaluate
def evaluate_policy(
    policy: Policy,
    task: SaccadeTask,
    out_dir: str | Path,
    *,
    n_chained: int = 1000,
    n_mild: int = 300,
    seed: int = 2024,
    snapshots: Sequence[tuple[str, Policy]] | None = None,
    weights_label: str = "full",
    title: str = "eyesim evaluation",
    notes: Sequence[str] = (),
    record: bool = False,
    record_max_saccades: int = 200,
    record_every: int = 2,
    recorder=None,
    recorder_episode: int | None = None,
    threshold_deg_s: float = 30.0,
    accuracy_limit_deg: float | None = None,
    overshoot_limit_pct: float = 0.5,
    skew_small_max_deg: float = 10.0,
    skew_large_min_deg: float = 50.0,
    profile_window_s: float = 0.3,
    listing_stride: int = 4,
    figures: bool = True,
    dpi: int = 100,
) -> dict:
    """Run every test set for ``policy`` (obs (N, 8) -> action (N, 9)) and write the outputs.

    Writes ``table1.json``, the six figures and ``report.md`` into ``out_dir`` (and
    ``saccades.rrd`` with ``record``: the first ``record_max_saccades`` saccades of the standard
    set, every ``record_every``-th step; the same saccades are also appended to ``recorder``, an
    open :class:`eyesim.recording.Recorder`, at episode ``recorder_episode``, e.g. a training
    run's recording and live viewer). ``snapshots``: (label, policy) pairs of training
    stages for Figs. 7 and 10 (default: only ``policy``, labelled "final"). ``weights_label``:
    the row of the paper's Table I to compare with. ``accuracy_limit_deg``: the accuracy
    criterion (default: that row's accuracy error). ``threshold_deg_s``: velocity threshold of
    duration and skewness. ``figures=False`` skips the PNGs (``dpi`` sets their resolution);
    ``listing_stride`` thins the samples drawn in Fig. 12. Returns the content of
    ``table1.json`` (NaN as None).
    """
    if weights_label not in PAPER_TABLE1:
        raise ValueError(f"weights_label must be one of {sorted(PAPER_TABLE1)}, "
                         f"got {weights_label!r}")
    if int(n_chained) < 1 or int(n_mild) < 0:
        raise ValueError(f"need n_chained >= 1 and n_mild >= 0, got {n_chained}, {n_mild}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if accuracy_limit_deg is None:
        accuracy_limit_deg = PAPER_TABLE1[weights_label]["accuracy_error_deg"]
    limits = {"accuracy_limit_deg": float(accuracy_limit_deg),
              "overshoot_limit_pct": float(overshoot_limit_pct),
              "threshold_deg_s": float(threshold_deg_s),
              "skew_small_max_deg": float(skew_small_max_deg),
              "skew_large_min_deg": float(skew_large_min_deg),
              "movement_threshold_deg_s": float(task.config.weights.duration_threshold_deg_s)}
    snapshots = list(snapshots) if snapshots else [("final", policy)]
    cfg = task.config

    # ---- chained sets
    std_res, std_states = testsets.chained(policy, task, int(n_chained), seed=seed)
    std_rule = (f"goals drawn like the training goals: r_y and r_z uniform in "
                f"+-{cfg.goal_range_deg:g} deg, redrawn until {cfg.min_amplitude_deg:g}-"
                f"{cfg.max_amplitude_deg:g} deg from the start; back to primary when the eye "
                f"leaves +-{cfg.reset_limit_deg:g} deg")
    test_sets = {"standard": _describe_set(std_res, std_states, task, std_rule, seed)}
    standard, std_arrays = _set_figures(std_res, threshold_deg_s, skew_small_max_deg,
                                        skew_large_min_deg)
    sets = {"standard": std_arrays}
    fits = {"standard": standard["main_sequence"]}
    mild = None
    if int(n_mild) > 0:
        mild_res, mild_states = testsets.chained(policy, task, int(n_mild), seed=seed, mild=True)
        test_sets["mild"] = _describe_set(
            mild_res, mild_states, task,
            "REFERENCE.md's milder set: 5-30 deg saccades in random directions within +-30 deg",
            seed)
        mild, mild_arrays = _set_figures(mild_res, threshold_deg_s, skew_small_max_deg,
                                         skew_large_min_deg)
        sets["mild"] = mild_arrays
        fits["mild"] = mild["main_sequence"]
        del mild_res

    # ---- sets from primary position
    stages, fig8, step_traj, fig9, fig11 = _from_primary_runs(policy, task, snapshots)
    hv = analysis.component_peak_velocities(fig11.trajectory)["horizontal"]
    horizontal = float(fig11.goal_deg[0, 1])
    cc = analysis.cross_coupling(hv, fig11.goal_deg[:, 0], horizontal_component_deg=horizontal)
    t = task.t
    pulse_vs_step = {
        "goals_deg": fig8.goal_deg,
        "settling_time_s": {"pulse_step": metrics.settling_time(t, fig8.trajectory.rotvec_deg),
                            "step_only": metrics.settling_time(t, step_traj.rotvec_deg)},
        "rise_time_s": {"pulse_step": rise_time(t, fig8.trajectory.rotvec_deg),
                        "step_only": rise_time(t, step_traj.rotvec_deg)},
        "accuracy_error_deg": {
            "pulse_step": fig8.metrics["accuracy_error_deg"],
            "step_only": metrics.accuracy_error(step_traj.rotvec_deg[:, -1], fig8.goal_deg)},
    }

    verdicts = {"standard": _verdicts(standard, accuracy_limit_deg, overshoot_limit_pct)}
    if mild is not None:
        verdicts["mild"] = _verdicts(mild, accuracy_limit_deg, overshoot_limit_pct)
    verdicts["cross_coupling"] = {"cos": "inside", "one": "outside"}.get(cc["nearer"], "n/a")
    human = analysis.human_likeness(jsonable(standard), jsonable(cc))

    out = dict(standard)  # the standard set's figures at the top level
    out.update(
        mild=mild,
        weights_label=weights_label,
        paper=PAPER_TABLE1[weights_label],
        human_band={k: list(v) for k, v in HUMAN_BAND.items()},
        criteria=limits,
        test_sets=test_sets,
        cross_coupling=cc,
        oblique_fig9={"goals_deg": fig9.goal_deg,
                      "amplitude_deg": fig9.metrics["amplitude_deg"],
                      "peak_velocity_deg_s": fig9.metrics["peak_velocity_deg_s"],
                      "peak_track_velocity_deg_s": fig9.metrics["peak_track_velocity_deg_s"]},
        pulse_vs_step=pulse_vs_step,
        training_stages=[label for label, _ in stages],
        verdicts=verdicts,
        score=human["score"],
        human_likeness=human,
        files=[f for f in OUTPUTS if figures or f not in FIGURES]
        + (["saccades.rrd"] if record else []),
    )
    out = jsonable(out)

    if figures:
        t_ms = 1e3 * t
        for fig, name in (
            (_plot_fig7(stages, t_ms), "fig7_training.png"),
            (_plot_fig8(fig8, step_traj, t_ms), "fig8_pulse_vs_step.png"),
            (_plot_fig9(fig9, sets, fits, profile_window_s), "fig9_main_sequence.png"),
            (_plot_fig10(stages), "fig10_trajectories.png"),
            (_plot_fig11(fig11, cc, profile_window_s), "fig11_cross_coupling.png"),
            (_plot_fig12(std_arrays["traj"], out, max(int(listing_stride), 1),
                         "standard set"), "fig12_listing.png"),
        ):
            fig.savefig(out_dir / name, dpi=dpi)

    if record or recorder is not None:
        if not _record(out_dir / "saccades.rrd" if record else None, std_res, task,
                       record_max_saccades, record_every, recorder, recorder_episode) and record:
            out["files"].remove("saccades.rrd")

    write_json(out_dir / "table1.json", out)
    report = out_dir / "report.md"
    text = _report(out, limits, title, notes)
    kept = _kept_sections(report)
    report.write_text(text + ("\n" + kept if kept else ""))
    return out


def _record(path: Path | None, res: SaccadeResult, task: SaccadeTask, max_saccades: int,
            every: int, recorder=None, episode: int | None = None) -> bool:
    """Write the first saccades of a set, with their pulses, to ``path`` (the chain of
    ``saccades.rrd``) and append them to ``recorder``; False if skipped."""
    try:
        from eyesim import recording
    except ImportError as exc:
        warnings.warn(f"eyesim.recording is not importable ({exc}); {path} not written",
                      stacklevel=3)
        return False
    n = min(int(max_saccades), res.trajectory.n)
    traj = res.trajectory[np.arange(n)]
    prm = {k: v[:n] for k, v in res.params.items()}
    pulses = np.radians(pulse.pulse(task.t, traj.u_deg[:, 0], prm["B"], prm["D"], prm["k"]))
    if path is not None:
        recording.record_saccades(path, traj, goals_deg=res.goal_deg[:n], pulses=pulses,
                                  every=int(every), app_id="eyesim-evaluation",
                                  model=task.rollout.model)
    if recorder is not None:
        recorder.log(traj, goals_deg=res.goal_deg[:n], pulses=pulses, every=int(every),
                     episode=episode, label="final_chain")
    return True


#: Sections other commands add to report.md (``agents.optimal``), kept when it is rewritten.
KEPT_SECTIONS = (("<!-- optimal:begin -->", "<!-- optimal:end -->"),)


def _kept_sections(report: Path) -> str:
    """The marked sections of an existing report.md, to carry over into the new one."""
    if not report.is_file():
        return ""
    text = report.read_text()
    kept = []
    for begin, end in KEPT_SECTIONS:
        b, e = text.find(begin), text.find(end)
        if b >= 0 and e > b:
            kept.append(text[b : e + len(end)] + "\n")
    return "".join(kept)
