"""The figures of an evaluation (Figs. 7-12 of the paper), drawn with matplotlib's Agg canvas.

:func:`write` draws all six from what :func:`eyesim.evaluate.evaluate_policy` simulated and
saves them as PNGs (:data:`FIGURES`); ``fig7`` ... ``fig12`` draw one each and return the
matplotlib ``Figure``. Nothing here simulates: every trace comes in as a result.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from eyesim import analysis, metrics, numfmt, testsets
from eyesim.analysis import HUMAN_BAND
from eyesim.env import SaccadeResult

FIGURES = (
    "fig7_training.png",
    "fig8_pulse_vs_step.png",
    "fig9_main_sequence.png",
    "fig10_trajectories.png",
    "fig11_cross_coupling.png",
    "fig12_listing.png",
)


def _finite(x) -> bool:
    return not numfmt.missing(x)


def _figure(nrows: int, ncols: int, size: tuple[float, float]):
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _stage_colors(n: int):
    cmap = colormaps["viridis"]
    return [cmap(x) for x in np.linspace(0.0, 0.9, max(n, 1))]


def fig7(stages, t_ms):
    """Fig. 7: r_z and r_y against time for the Fig. 7 goals, one colour per training stage."""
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


def fig8(res: SaccadeResult, step_traj, t_ms):
    """Fig. 8: pulse-step against step-only responses (amplitude and motor commands)."""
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


def fig9(oblique: SaccadeResult, sets: dict, fits: dict, window_s: float):
    """Fig. 9: oblique velocity profiles; the main sequence of the chained sets, fits and band."""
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
        if _finite(fit["vmax"]):
            ax[0, 1].plot(a, analysis.main_sequence(a, fit["vmax"], fit["c"]), color=c,
                          label=f"fit: Vmax {fit['vmax']:.0f} deg/s, C {fit['c']:.1f} deg")
    std = fits.get("standard", {})
    if _finite(std.get("vmax")):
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


def fig10(stages):
    """Fig. 10: the Fig. 7 saccades in front view and torsion, one colour per training stage."""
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


def fig11(res: SaccadeResult, cc: dict, window_s: float):
    """Fig. 11: component velocities and the relative horizontal peak velocity (cross-coupling)."""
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


def fig12(traj, row: dict, stride: int, description: str):
    """Fig. 12: Listing's plane of the chained set in three views, with the fitted plane."""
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
        if yi == 0 and _finite(plane["a0"]):
            x = np.linspace(*a.get_xlim(), 50)
            slope = plane["a2"] if xi == 2 else plane["a1"]
            a.plot(x, plane["a0"] + slope * x, color="tab:red", lw=1, label="fitted plane")
            a.axhline(0.0, color="k", lw=0.8, ls=":", label="r_x = 0")
            a.legend(fontsize=7)
    fig.suptitle(
        f"Fig. 12: Listing's plane, {row['n_saccades']} chained saccades ({description}); "
        f"SD of r_x {numfmt.fixed(row['listing_sd_deg'])} deg axis*angle = "
        f"{numfmt.fixed(row['listing_sd_er_deg'])} Euler-Rodrigues", fontsize=10)
    return fig



#: Drawn only for a plant with nominal (not built-in) antagonists, e.g. eye6.
PAIRING_FIGURE = "fig13_motor_pairing.png"


def fig13(pairing: dict):
    """Emergent pairing: correlations of the motors' changes across the standard set, with the
    nominal antagonist pairs outlined (reciprocal innervation shows as r near -1)."""
    r = np.array(pairing["r"], dtype=float)
    names = pairing["motors"]
    fig, ax = _figure(1, 1, (6.4, 5.4))
    ax = ax[0, 0]
    im = ax.imshow(r, vmin=-1.0, vmax=1.0, cmap="RdBu_r")
    ax.set_xticks(range(len(names)), names)
    ax.set_yticks(range(len(names)), names)
    for i in range(len(names)):
        for j in range(len(names)):
            if np.isfinite(r[i, j]):
                ax.text(j, i, f"{r[i, j]:.2f}", ha="center", va="center", fontsize=8)
    index = {n: i for i, n in enumerate(names)}
    for pair in pairing["pairs"]:
        a, b = (index[x] for x in pair.split("-"))
        for i, j in ((a, b), (b, a)):
            ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, lw=2.0,
                                       ec="k"))
    fig.colorbar(im, ax=ax, label="correlation of the motor-angle changes")
    ax.set_title(f"motor pairing, {pairing['n_saccades']} saccades (boxes: nominal "
                 "antagonists)")
    return fig


def write(out_dir: str | Path, *, t: np.ndarray, stages: Sequence[tuple[str, SaccadeResult]],
          fig8_result: SaccadeResult, step_traj, fig9_result: SaccadeResult,
          fig11_result: SaccadeResult, cross_coupling: dict, sets: dict, fits: dict,
          listing_traj, table: dict, window_s: float = 0.3, listing_stride: int = 4,
          dpi: int = 100, pairing: dict | None = None) -> list[Path]:
    """Draw the six figures and save them into ``out_dir`` as :data:`FIGURES`.

    ``t`` (s) the task's sample times; ``stages`` (label, Fig. 7 set result) per training
    stage (Figs. 7 and 10); ``fig8_result`` and ``step_traj`` the pulse-step and step-only
    responses to the Fig. 8 goals; ``fig9_result`` the oblique set and ``sets`` / ``fits``
    each chained set's per-saccade arrays and main-sequence fit (Fig. 9); ``fig11_result``
    and ``cross_coupling`` the Fig. 11 set and its analysis; ``listing_traj`` the chained
    trajectories and ``table`` the ``table1.json`` content of Fig. 12 (every
    ``listing_stride``-th sample drawn). ``window_s``: the time window of the velocity
    profiles. Returns the paths written.
    """
    out_dir = Path(out_dir)
    t_ms = 1e3 * np.asarray(t)
    drawn = (
        fig7(stages, t_ms),
        fig8(fig8_result, step_traj, t_ms),
        fig9(fig9_result, sets, fits, window_s),
        fig10(stages),
        fig11(fig11_result, cross_coupling, window_s),
        fig12(listing_traj, table, max(int(listing_stride), 1), "standard set"),
    )
    paths = []
    names = FIGURES
    if pairing is not None:
        drawn, names = (*drawn, fig13(pairing)), (*FIGURES, PAIRING_FIGURE)
    for fig, name in zip(drawn, names, strict=True):
        fig.savefig(out_dir / name, dpi=dpi)
        paths.append(out_dir / name)
    return paths
