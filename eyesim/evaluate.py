"""A policy -> the test sets of docs/reference/human.md -> table1.json, Figs. 7-12 and report.md.

:func:`evaluate_policy` takes a policy callable (obs -> action) and a task; a training run's
checkpoint is evaluated by ``python -m agents.evaluate run_dir=PATH`` (``make report``,
:func:`agents.evaluate.evaluate_run`, also called at the end of training).

Test sets (fixed seeds, :mod:`eyesim.testsets`):

* the standard chained set: ``n_chained`` saccades in one chain from primary position, goals
  drawn like the training goals -> the paper's Table I row, Listing's plane, main sequence,
  duration and skewness against amplitude (Figs. 9 right, 12);
* the milder chained set (5-30 deg saccades within +-30 deg): the same figures, reported beside
  the standard ones, since torsion depends on the goal distribution;
* from primary position: the Fig. 7 goals at the training snapshots (Figs. 7 and 10, once
  per snapshot), the Fig. 8 goals with pulse-step against step-only commands (the same D and
  k, the direct path p(t) of eq. 2 removed), the Fig. 9 oblique set (velocity profiles) and
  the Fig. 11 set (component cross-coupling).

This module simulates and measures; the figures are drawn by :mod:`eyesim.figures` and
report.md is written by :mod:`eyesim.report` (its tables are rows of one table there).

Orientation angles are axis * angle degrees unless a name says ``er`` (Euler-Rodrigues
"degrees", tan(theta/2) n times 180/pi; the unit the paper's Table I torsion is held against).
In ``table1.json`` a figure that could not be computed (NaN) is ``null``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from eyesim import analysis, metrics, pulse, report, testsets
from eyesim import figures as figs
from eyesim.analysis import HUMAN_BAND, PAPER_TABLE1
from eyesim.atomic import write_atomic
from eyesim.env import SaccadeResult, SaccadeTask
from eyesim.figures import FIGURES
from eyesim.jsonio import jsonable, write_json
from eyesim.report import ENERGY_UNIT

Policy = Callable[[np.ndarray], np.ndarray]

OUTPUTS = ("table1.json", *FIGURES, "report.md")


# ------------------------------------------------------------------------------ helpers
def _num(x) -> float:
    """A float, NaN for None."""
    return float("nan") if x is None else float(x)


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


def set_figures(res: SaccadeResult, threshold_deg_s: float = 30.0,
                skew_small_max_deg: float = 10.0,
                skew_large_min_deg: float = 50.0) -> tuple[dict, dict]:
    """Table I row and the main-sequence, duration, skewness and torsion fits of one set.

    Returns (figures for JSON, per-saccade arrays for plotting); diverged saccades are left
    out of the fits (``table1_row`` counts them).
    """
    return trajectory_figures(res.trajectory, res.metrics, res.costs["energy"], res.diverged,
                              threshold_deg_s, skew_small_max_deg, skew_large_min_deg)


def trajectory_figures(traj, met: dict, energy, diverged, threshold_deg_s: float = 30.0,
                       skew_small_max_deg: float = 10.0,
                       skew_large_min_deg: float = 50.0) -> tuple[dict, dict]:
    """:func:`set_figures` of saccades given as their trajectory, metrics
    (:func:`eyesim.metrics.saccade_metrics`), energy costs and divergence flags."""
    row = analysis.table1_row(met["accuracy_error_deg"], met["settling_time_s"],
                              met["overshoot_pct"], energy, traj)
    row["energy_unit"] = ENERGY_UNIT
    keep = ~np.asarray(diverged, bool)
    row["movement_duration_s"] = analysis._nanmean(met["movement_duration_s"][keep])
    slack = np.asarray(met["slack_time_s"])[keep]
    row["slack"] = {"fraction": float(np.mean(slack > 0)) if slack.size else float("nan"),
                    "mean_time_s": analysis._nanmean(slack)}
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


# ------------------------------------------------------------------------------ evaluate
def evaluate_policy(
    policy: Policy,
    task: SaccadeTask,
    out_dir: str | Path,
    *,
    n_chained: int = 1000,
    n_mild: int = 300,
    seed: int = testsets.EVAL_SEED,
    snapshots: Sequence[tuple[str, Policy]] | None = None,
    weights_label: str = "full",
    reward_name: str | None = None,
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
    the row of the paper's Table I to compare with; ``reward_name``: what report.md calls the
    reward (default: ``weights_label``; e.g. ``human``, compared with the ``full`` row).
    ``accuracy_limit_deg``: the accuracy criterion (default: that row's accuracy error).
    ``threshold_deg_s``: velocity threshold of duration and skewness. ``figures=False`` skips
    the PNGs (``dpi`` sets their resolution); ``listing_stride`` thins the samples drawn in
    Fig. 12. Returns the content of ``table1.json`` (NaN as None).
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
    standard, std_arrays = set_figures(std_res, threshold_deg_s, skew_small_max_deg,
                                        skew_large_min_deg)
    sets = {"standard": std_arrays}
    fits = {"standard": standard["main_sequence"]}
    mild = None
    if int(n_mild) > 0:
        mild_res, mild_states = testsets.chained(policy, task, int(n_mild), seed=seed, mild=True)
        test_sets["mild"] = _describe_set(
            mild_res, mild_states, task,
            "the milder set of docs/reference/human.md: 5-30 deg saccades in random directions "
            "within +-30 deg",
            seed)
        mild, mild_arrays = set_figures(mild_res, threshold_deg_s, skew_small_max_deg,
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
    pairing = None
    if task.plant.nominal_antagonists:  # do agonist-antagonist pairs emerge? (eye6)
        ok = ~np.asarray(std_res.diverged, bool)
        u = std_res.trajectory.u_deg
        pairing = analysis.motor_pairing((u[:, -1] - u[:, 0])[ok], task.plant.motor_names,
                                         task.plant.nominal_antagonists)

    out = dict(standard)  # the standard set's figures at the top level
    out.update(
        plant=task.config.plant,
        model_file=task.config.model_file,
        mild=mild,
        weights_label=weights_label,
        reward_name=reward_name or weights_label,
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
        motor_pairing=pairing,
        files=[f for f in OUTPUTS if figures or f not in FIGURES]
        + ([figs.PAIRING_FIGURE] if figures and pairing is not None else [])
        + (["saccades.rrd"] if record else []),
    )
    out = jsonable(out)

    if figures:
        figs.write(out_dir, t=t, stages=stages, fig8_result=fig8, step_traj=step_traj,
                   fig9_result=fig9, fig11_result=fig11, cross_coupling=cc, sets=sets,
                   fits=fits, listing_traj=std_arrays["traj"], table=out,
                   window_s=profile_window_s, listing_stride=listing_stride, dpi=dpi,
                   pairing=pairing)

    if record or recorder is not None:
        if not _record(out_dir / "saccades.rrd" if record else None, std_res, task,
                       record_max_saccades, record_every, recorder, recorder_episode) and record:
            out["files"].remove("saccades.rrd")

    write_json(out_dir / "table1.json", out)
    path = out_dir / "report.md"
    notes = [f"Plant: `{task.config.plant}`, model `{task.config.model_file}`.", *notes]
    text = report.render(out, title, notes)
    kept = report.kept_sections(path.read_text()) if path.is_file() else ""
    write_atomic(path, text + ("\n" + kept if kept else ""))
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
