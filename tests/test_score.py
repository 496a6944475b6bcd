"""The human-likeness score (issue 15): 0 inside every band, growing outside one."""

from __future__ import annotations

import numpy as np
import pytest

from eyesim import analysis, evaluate
from eyesim.analysis import HUMAN_BAND, SCORE_TERMS
from eyesim.env import SaccadeTask


def inside_every_band() -> dict:
    """Figures as in table1.json, each in the middle of its band."""
    mid = {k: 0.5 * (lo + hi) for k, (lo, hi) in HUMAN_BAND.items()}
    return {
        "main_sequence": {"vmax": mid["vmax_deg_s"], "c": mid["c_deg"]},
        "duration": {"d0_ms": mid["d0_ms"], "d_ms_per_deg": mid["d_ms_per_deg"]},
        "skewness": {"mean_small": mid["skewness_small"], "mean_large": mid["skewness_large"]},
        "cross_coupling": {"rms_to_cos": 0.05, "rms_to_one": 0.2},
        "listing_fit_sd_deg": 0.4,
        "transient_torsion": {"p95_deg": 1.0},
        "accuracy_error_deg": 0.3,
        "overshoot_pct": 0.1,
    }


def test_zero_inside_every_band():
    s = analysis.human_likeness(inside_every_band())
    assert s["score"] == 0.0 and s["n_outside"] == 0 and s["n_na"] == 0
    assert set(s["terms"]) == set(SCORE_TERMS)


MOVES = {  # property -> (where in the figures, value just outside its band's upper edge)
    "vmax_deg_s": (("main_sequence", "vmax"), 750.0),
    "c_deg": (("main_sequence", "c"), 15.0),
    "d0_ms": (("duration", "d0_ms"), 30.0),
    "d_ms_per_deg": (("duration", "d_ms_per_deg"), 3.0),
    "skewness_small": (("skewness", "mean_small"), 0.5),
    "skewness_large": (("skewness", "mean_large"), 0.25),
    "listing_thickness_deg": (("listing_fit_sd_deg",), 1.0),
    "transient_torsion_deg": (("transient_torsion", "p95_deg"), 2.0),
    "accuracy_error_deg": (("accuracy_error_deg",), analysis.SCORE_ACCURACY_LIMIT_DEG),
    "overshoot_pct": (("overshoot_pct",), analysis.SCORE_OVERSHOOT_LIMIT_PCT),
}


def _set(fig, path, value):
    for key in path[:-1]:
        fig = fig[key]
    fig[path[-1]] = value


@pytest.mark.parametrize("name", sorted(MOVES))
def test_grows_as_one_property_leaves_its_band(name):
    path, edge = MOVES[name]
    lo, hi = SCORE_TERMS[name][1]
    width = hi - lo if lo > 0 else hi
    scores = []
    for out in (0.0, 0.1, 0.5, 2.0):  # band widths past the upper edge
        fig = inside_every_band()
        _set(fig, path, edge + out * width)
        s = analysis.human_likeness(fig)
        scores.append(s["score"])
        assert s["terms"][name] == pytest.approx(out)
        assert all(t == 0 for n, t in s["terms"].items() if n != name)
    assert scores[0] == 0 and np.all(np.diff(scores) > 0)
    if lo > 0:  # below the lower edge too
        fig = inside_every_band()
        _set(fig, path, lo - 0.5 * width)
        assert analysis.human_likeness(fig)["terms"][name] == pytest.approx(0.5)


def test_cross_coupling_and_unmeasured_terms():
    fig = inside_every_band()
    fig["cross_coupling"] = {"rms_to_cos": 0.3, "rms_to_one": 0.2}  # nearer 1: outside
    assert analysis.human_likeness(fig)["terms"]["cross_coupling"] == pytest.approx(0.5)
    fig = inside_every_band()
    fig["main_sequence"]["vmax"] = None  # a failed fit
    s = analysis.human_likeness(fig)
    assert s["terms"]["vmax_deg_s"] == analysis.SCORE_NA_TERM and s["n_na"] == 1


@pytest.fixture(scope="module")
def task():
    t = SaccadeTask()
    yield t
    t.rollout.close()


def test_table1_and_report_carry_the_score_and_both_durations(task, tmp_path):
    out = evaluate.evaluate_policy(lambda o: np.zeros((len(o), 9)), task, tmp_path,
                                   n_chained=30, n_mild=0, seed=3, figures=False)
    hl = out["human_likeness"]
    assert out["score"] == pytest.approx(sum(hl["terms"].values())) and out["score"] > 0
    assert hl["terms"]["accuracy_error_deg"] > 0  # the eye never leaves primary position
    text = (tmp_path / "report.md").read_text()
    assert "## Human-likeness score" in text and "movement duration (s)" in text
    assert "95% settling time (s)" in text
    assert "movement_duration_s" in out and "settling_time_s" in out
