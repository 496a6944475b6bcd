"""eyesim.report: report.md's tables come from one table of rows, shared with the ablation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents import ablation
from eyesim import evaluate, report, testsets
from eyesim.env import SaccadeTask


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    """A small evaluation of a fixed linear policy; the Fig. 7 goal sets it simulated."""
    out_dir = tmp_path_factory.mktemp("eval")
    task = SaccadeTask()
    w = np.random.default_rng(0).normal(size=(8, 9)) * 0.7
    fig7_runs = []
    from_primary = testsets.from_primary

    def counting(policy, task_, goals):
        if np.array_equal(np.asarray(goals, float), np.asarray(testsets.FIG7_GOALS, float)):
            fig7_runs.append(policy)
        return from_primary(policy, task_, goals)

    mp = pytest.MonkeyPatch()
    mp.setattr(testsets, "from_primary", counting)
    try:
        stages = [("early", lambda o: np.tanh(np.asarray(o) @ (0.3 * w))),
                  ("final", lambda o: np.tanh(np.asarray(o) @ w))]
        out = evaluate.evaluate_policy(stages[1][1], task, out_dir, n_chained=20, n_mild=10,
                                       seed=3, snapshots=stages, figures=False)
    finally:
        mp.undo()
        task.rollout.close()
    return out, out_dir, fig7_runs, stages


def _has(table: dict, path: tuple[str, ...]) -> bool:
    for k in path:
        if not isinstance(table, dict) or k not in table:
            return False
        table = table[k]
    return True


def test_every_row_is_a_figure_of_table1_and_a_line_of_the_report(evaluated):
    out, out_dir, _, _ = evaluated
    table = json.loads((out_dir / "table1.json").read_text())
    text = (out_dir / "report.md").read_text()
    for section in report.SECTIONS:
        head = f"## {section.title.format_map(table['criteria'])}\n"
        assert head in text
        block = text.split(head, 1)[1].split("\n## ", 1)[0]
        for row in section.rows:
            assert _has(table, row.path), row.key
            assert _has(table["mild"], row.path), row.key
            if row.verdict is not None:
                assert row.verdict in table["verdicts"]["standard"], row.key
            if row.human is not None:
                assert row.human in table["human_band"], row.key
        # the section's table: the header, then one line per row, in order
        body = [ln for ln in block.splitlines() if ln.startswith("| ")][1:]
        assert [ln.split(" | ")[0][2:] for ln in body] == \
            [r.label_text(table["criteria"]) for r in section.rows]
    # a row's cells as the report prints them
    row = report.ROWS["accuracy_error_deg"]
    acc = next(ln for ln in text.splitlines() if ln.startswith("| accuracy error (deg) |"))
    cells = [c.strip() for c in acc.split("|")[1:-1]]
    assert cells[1] == f"{table['accuracy_error_deg']:.2f}"
    assert cells[3] == "0.64"  # the paper's full-reward row
    assert cells[4] == row.band_text(table["criteria"]) == "<= 0.64 deg (the paper's value; " \
        "no human figure)"
    assert cells[5] == table["verdicts"]["standard"]["accuracy_error_deg"]


def test_the_ablation_columns_are_rows_of_the_reports_table1():
    table1 = next(s for s in report.SECTIONS if s.title == "Table I")
    keys = [r.key for r in table1.rows]
    assert ablation.TABLE1_COLUMNS is report.TABLE1_COLUMNS
    assert set(ablation.TABLE1_COLUMNS) <= set(keys)
    # the paper's value beside a column is the row's own, in the same unit
    assert ablation.PAPER_BESIDE == {c: report.ROWS[c].paper for c in ablation.TABLE1_COLUMNS
                                     if report.ROWS[c].paper}
    assert ablation.PAPER_BESIDE["listing_sd_er_deg"] == "listing_sd_deg"
    assert "listing_sd_deg" not in ablation.PAPER_BESIDE  # ER beside axis*angle: not the same


def test_the_fig7_set_is_simulated_once_per_training_stage(evaluated):
    out, _, fig7_runs, stages = evaluated
    assert out["training_stages"] == ["early", "final"]
    assert fig7_runs == [p for _, p in stages]


def test_kept_sections_and_put_section():
    sec = f"{report.OPTIMAL_BEGIN}\nnew\n{report.OPTIMAL_END}\n"
    text = f"# r\n\n{report.OPTIMAL_BEGIN}\nold\n{report.OPTIMAL_END}\n\n## after\n"
    assert report.kept_sections(text) == f"{report.OPTIMAL_BEGIN}\nold\n{report.OPTIMAL_END}\n"
    assert report.kept_sections("# no sections\n") == ""
    assert report.put_section(text, sec) == f"# r\n\n{sec}\n## after\n"
    assert report.put_section("# r\n", sec) == f"# r\n\n{sec}"
    assert report.put_section("", sec) == sec
