"""``report.md``: its tables of figures, built from one table of rows shared with the ablation.

:data:`SECTIONS` is the table: each :class:`Row` names a figure of ``table1.json`` (its key,
dotted for nested figures), the report's label, its unit, the paper's Table I value beside
it, the human band or criterion it is held against, its verdict and its format. The report
(:func:`render`) prints the rows section by section; the ablation of a sweep
(``agents.ablation``) takes its Table I columns (:data:`TABLE1_COLUMNS`) and the paper's
value beside each (:func:`paper_beside`) from the same rows.

Other commands add sections of their own to report.md between markers (:data:`KEPT_SECTIONS`,
e.g. ``agents.optimal``'s); :func:`kept_sections` and :func:`put_section` carry them over
when the report is rewritten.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from eyesim import numfmt, testsets
from eyesim.analysis import HUMAN_BAND, PAPER_TABLE1, SCORE_NA_TERM

#: Unit of the energy cost (eq. 9, reference code): integrated squared motor velocity.
ENERGY_UNIT = "deg^2/s"


@dataclass(frozen=True)
class Row:
    """One figure of ``table1.json`` as a row of the report's tables.

    ``label``, ``band`` and ``paper_text`` are templates filled with the evaluation's
    criteria (``table1.json``'s ``criteria``: ``{accuracy_limit_deg:.2f}``, ...); ``label``
    gets `` (unit)`` appended unless it places ``{unit}`` itself. ``band`` may place
    ``{human}``: the band ``HUMAN_BAND[human]`` with ``band_digits`` decimals.
    ``paper`` is the key of the paper's Table I value in the same unit (the ablation shows
    it beside the column too); ``paper_text`` may place ``{paper}`` or any key of the
    paper's row (``{listing_sd_deg}``), with ``paper_digits`` decimals.
    ``verdict``: the key of the row's verdict in ``table1.json``'s ``verdicts`` (None: no
    band, "not judged"). ``digits``: decimals of the value.
    """

    key: str
    label: str
    unit: str = ""
    paper: str | None = None
    paper_text: str | None = None
    paper_digits: int = 2
    band: str = "-"
    human: str | None = None
    band_digits: int = 2
    verdict: str | None = None
    digits: int = 2

    @property
    def path(self) -> tuple[str, ...]:
        return tuple(self.key.split("."))

    def value(self, table: dict | None):
        """The row's figure in ``table`` (a ``table1.json`` dict), None if absent."""
        d = table
        for k in self.path:
            if not isinstance(d, dict):
                return None
            d = d.get(k)
        return d

    def label_text(self, criteria: dict) -> str:
        text = self.label if "{unit}" in self.label or not self.unit \
            else f"{self.label} ({{unit}})"
        return text.format_map({**criteria, "unit": self.unit})

    def band_text(self, criteria: dict) -> str:
        human = numfmt.band(*HUMAN_BAND[self.human], self.band_digits) if self.human else ""
        return self.band.format_map({**criteria, "human": human})

    def paper_value_text(self, paper: dict, criteria: dict) -> str:
        text = self.paper_text if self.paper_text is not None \
            else ("{paper}" if self.paper else "-")
        cells = {k: numfmt.fixed(v, self.paper_digits) for k, v in paper.items()}
        own = numfmt.fixed(paper.get(self.paper), self.paper_digits) if self.paper else "-"
        return text.format_map({**criteria, **cells, "paper": own})


@dataclass(frozen=True)
class Section:
    """A table of report.md: a title (a template, like the rows'), rows, a note under it."""

    title: str
    rows: tuple[Row, ...]
    note: str = ""


_SD_BAND = "{human} deg axis*angle"

SECTIONS: tuple[Section, ...] = (
    Section("Table I", (
        Row("accuracy_error_deg", "accuracy error", "deg", paper="accuracy_error_deg",
            band="<= {accuracy_limit_deg:.2f} deg (the paper's value; no human figure)",
            verdict="accuracy_error_deg"),
        Row("settling_time_s", "95% settling time", "s", paper="settling_time_s",
            band="none (95% settling is not the human duration measure)"),
        Row("movement_duration_s", "movement duration ({unit}), eye speed above "
            "{movement_threshold_deg_s:.0f} deg/s, first onset to last offset", "s",
            band="none (the D = D0 + d A fit below is held against the human band)", digits=3),
        Row("listing_mean_er_deg", "mean r_x, fixed plane r_x = 0", "ER deg",
            paper="listing_mean_deg", band="none"),
        Row("listing_mean_deg", "mean r_x, fixed plane r_x = 0", "deg", band="none"),
        Row("listing_sd_er_deg", "SD of r_x ({unit}; held against the paper)", "ER deg",
            paper="listing_sd_deg", band="see the axis*angle row"),
        Row("listing_sd_deg", "SD of r_x", "deg", paper_text="{listing_sd_deg} ER",
            band=_SD_BAND, human="listing_sd_deg", verdict="listing_sd_deg"),
        Row("listing_fit_sd_deg", "SD about the fitted plane, all samples", "deg",
            band=_SD_BAND, human="listing_sd_deg", verdict="listing_fit_sd_deg"),
        Row("listing_fit_sd_er_deg", "SD about the fitted plane, all samples", "ER deg",
            band="none"),
        Row("listing_endpoint_sd_deg", "SD about the fitted plane, endpoints", "deg",
            band=_SD_BAND, human="listing_sd_deg", verdict="listing_endpoint_sd_deg"),
        Row("transient_torsion.p95_deg",
            "transient torsion, 95th percentile of the per-saccade peak", "deg",
            paper_text="within 2 deg (Fig. 10)", band=_SD_BAND, human="transient_torsion_deg",
            verdict="transient_torsion_p95_deg"),
        Row("overshoot_pct", "overshoot", "%", paper="overshoot_pct", paper_digits=1,
            band="<= {overshoot_limit_pct:g} % (this project's tolerance, not a published "
            "human figure)", verdict="overshoot_pct"),
        Row("energy", "energy", ENERGY_UNIT, paper="energy", paper_digits=0,
            paper_text="{paper} (the paper's kJ kg^-1 m^-2, not comparable)", band="none",
            digits=1),
        Row("slack.fraction", "saccades with a slack string (tension 0 at some sample)",
            digits=3),
        Row("n_saccades", "saccades used", paper_text="1000"),
        Row("n_diverged", "diverged simulations"),
    ), note="The paper's Listing's-plane columns are compared in Euler-Rodrigues units "
            "(docs/reference/human.md: the paper plots tan(theta/2) n in degrees); the human band "
            "is the SD of torsion in axis*angle degrees."),
    Section("Main sequence, V = Vmax (1 - exp(-A / C)), peak eye speed |w|", (
        Row("main_sequence.vmax", "Vmax", "deg/s", paper_text="saturating (Fig. 9)",
            band="{human} deg/s", human="vmax_deg_s", band_digits=0, verdict="vmax_deg_s",
            digits=0),
        Row("main_sequence.c", "C", "deg", band="{human} deg", human="c_deg", band_digits=0,
            verdict="c_deg", digits=1),
        Row("main_sequence.saturation_ratio", "saturation V(40) / V(10)",
            band="{human} (a linear law gives 4)", human="saturation_ratio", band_digits=1,
            verdict="saturation_ratio"),
        Row("main_sequence.r2", "R^2 of the fit"),
        Row("main_sequence_track.vmax", "Vmax of peak track velocity", "deg/s", digits=0),
    )),
    Section("Duration, D = D0 + d A (velocity threshold {threshold_deg_s:g} deg/s)", (
        Row("duration.d0_ms", "D0", "ms", band="{human} ms", human="d0_ms", band_digits=0,
            verdict="d0_ms", digits=1),
        Row("duration.d_ms_per_deg", "d", "ms/deg", band="{human} ms/deg",
            human="d_ms_per_deg", band_digits=1, verdict="d_ms_per_deg"),
        Row("duration.r2", "R^2 of the fit"),
    )),
    Section("Skewness (acceleration time / duration)", (
        Row("skewness.mean_small", "mean, A <= {skew_small_max_deg:g} deg",
            band="{human} (about 0.45)", human="skewness_small", verdict="skewness_small"),
        Row("skewness.n_small", "saccades in that bin"),
        Row("skewness.mean_large", "mean, A >= {skew_large_min_deg:g} deg",
            band="{human} (about 0.20)", human="skewness_large", verdict="skewness_large"),
        Row("skewness.n_large", "saccades in that bin"),
        Row("skewness.slope_per_deg", "slope", "1/deg", band="< 0 (falls with amplitude)",
            verdict="skewness_slope", digits=4),
    ), note="The +-0.05 skewness bands are this project's tolerance around Collewijn's "
            "figures."),
)

#: Every row of the report, by its ``table1.json`` key.
ROWS: dict[str, Row] = {r.key: r for s in SECTIONS for r in s.rows}

#: The Table I columns of the sweep's ablation (``agents.ablation``), in its order; each is a
#: row of :data:`SECTIONS`' Table I: accuracy error, 95% settling time, Listing's plane
#: (distance to r_x = 0 and its SD, in Euler-Rodrigues and axis * angle degrees; SD about the
#: fitted plane over all samples and over endpoints), overshoot, energy.
TABLE1_COLUMNS: tuple[str, ...] = (
    "accuracy_error_deg",
    "settling_time_s",
    "listing_mean_er_deg",
    "listing_sd_er_deg",
    "listing_mean_deg",
    "listing_sd_deg",
    "listing_fit_sd_deg",
    "listing_endpoint_sd_deg",
    "overshoot_pct",
    "energy",
)


def paper_beside(columns: Sequence[str] = TABLE1_COLUMNS) -> dict[str, str]:
    """Column -> the key of ``PAPER_TABLE1`` in the same unit, for the columns that have one.

    The paper's Listing's-plane figures are Euler-Rodrigues "degrees" (docs/reference/human.md), so
    they sit beside the ``*_er_deg`` columns; its energy is in its own unit
    (kJ kg^-1 m^-2), shown but not comparable.
    """
    return {c: ROWS[c].paper for c in columns if c in ROWS and ROWS[c].paper}


# ------------------------------------------------------------------------------ report.md
_HEAD = ("| property | standard set | milder set | paper | human band / criterion "
         "| verdict (standard) | verdict (milder) |\n|---|---|---|---|---|---|---|")


def _row_line(row: Row, out: dict, criteria: dict, paper: dict) -> str:
    mild = out.get("mild")
    v_std, v_mild = out["verdicts"]["standard"], out["verdicts"].get("mild", {})
    vs = v_std.get(row.verdict, "not judged") if row.verdict else "not judged"
    if not mild:
        vm = "n/a"
    else:
        vm = v_mild.get(row.verdict, "not judged") if row.verdict else "not judged"
    return (f"| {row.label_text(criteria)} | {numfmt.fixed(row.value(out), row.digits)} "
            f"| {numfmt.fixed(row.value(mild or {}), row.digits)} "
            f"| {row.paper_value_text(paper, criteria)} | {row.band_text(criteria)} "
            f"| {vs} | {vm} |")


def section_lines(section: Section, out: dict) -> list[str]:
    """One table of report.md (title, header, rows, note) for ``out`` (table1.json)."""
    criteria = out["criteria"]
    paper = PAPER_TABLE1[out["weights_label"]]
    lines = [f"## {section.title.format_map(criteria)}", "", _HEAD]
    lines += [_row_line(r, out, criteria, paper) for r in section.rows]
    lines.append("")
    if section.note:
        lines += [section.note, ""]
    return lines


def render(out: dict, title: str, notes: Sequence[str] = ()) -> str:
    """The text of report.md from ``out``, the content of ``table1.json``."""
    label = out["weights_label"]
    name = out.get("reward_name") or label  # table1.json files older than reward_name
    lines = [f"# {title}", ""]
    lines += [f"- {n}" for n in notes]
    lines += [
        f"- Reward weights: **{name}** (paper column: Table I row `{label}`)." if name == label
        else f"- Reward weights: **{name}**, not a row of the paper's Table I (paper column: "
             f"Table I row `{label}`).",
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
    ]
    for section in SECTIONS:
        lines += section_lines(section, out)
    hl = out["human_likeness"]
    lines += [
        "## Human-likeness score",
        "",
        f"**S = {numfmt.fixed(hl['score'], 3)}** (standard set; 0 = every property inside its "
        f"band; {hl['n_outside']} outside, {hl['n_na']} not measured). Each term is the "
        "distance outside the band divided by the band width (by the limit for a one-sided "
        f"band); a property that could not be measured counts {SCORE_NA_TERM:g} (docs/score.md).",
        "",
        "| property | value | band | term |",
        "|---|---|---|---|",
    ]
    for name, term in hl["terms"].items():
        lines.append(f"| {name} | {numfmt.fixed(hl['values'][name], 3)} | "
                     f"{numfmt.band(*hl['bands'][name])} | {numfmt.fixed(term, 3)} |")
    lines.append("")
    cc = out["cross_coupling"]
    lines += [
        "## Cross-coupling (Fig. 11)",
        "",
        "| property | measured | paper | human band / criterion | verdict |",
        "|---|---|---|---|---|",
        f"| RMS distance to cos(direction) | {numfmt.fixed(cc['rms_to_cos'], 3)} | close to "
        "cos | - | - |",
        f"| RMS distance to 1 (independent components) | {numfmt.fixed(cc['rms_to_one'], 3)} "
        "| far from 1 | - | - |",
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
        cells = [ps[k][who][i] for k in ("settling_time_s", "rise_time_s")
                 for who in ("pulse_step", "step_only")]
        lines.append(f"| ({g[0]:g}, {g[1]:g}) | "
                     + " | ".join(numfmt.fixed(c, 3) for c in cells) + " |")
    pairing = out.get("motor_pairing")
    if pairing:
        lines += [
            "",
            f"## Motor pairing ({pairing['n_saccades']} saccades of the standard set)",
            "",
            "Correlation, across saccades, of the changes of two motors' final angles (end - "
            "start): reciprocal innervation of an agonist-antagonist pair shows as r near -1. "
            "No pair is built into the plant; the nominal antagonists are anatomy's.",
            "",
            "| nominal pair | r | goal |",
            "|---|---|---|",
        ]
        lines += [f"| {k} | {numfmt.fixed(v, 3)} | <= -0.7 |" for k, v in
                  pairing["pairs"].items()]
        lines += ["", "| motor | strongest anti-correlated partner | r |", "|---|---|---|"]
        lines += [f"| {m} | {p['motor']} | {numfmt.fixed(p['r'], 3)} |"
                  for m, p in pairing["strongest_partner"].items()]
    lines += ["", "## Files", ""]
    lines += [f"- `{f}`" for f in out["files"]]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ sections of others
#: The section ``agents.optimal`` puts into report.md (:func:`eyesim.optimal.report_section`).
OPTIMAL_BEGIN = "<!-- optimal:begin -->"
OPTIMAL_END = "<!-- optimal:end -->"
#: Sections other commands add to report.md, kept when :func:`render`'s report is rewritten.
KEPT_SECTIONS = ((OPTIMAL_BEGIN, OPTIMAL_END),)


def kept_sections(text: str) -> str:
    """The marked sections (:data:`KEPT_SECTIONS`) of a report's text, each with its markers
    and a newline, to carry over into the new report."""
    kept = []
    for begin, end in KEPT_SECTIONS:
        b, e = text.find(begin), text.find(end)
        if b >= 0 and e > b:
            kept.append(text[b : e + len(end)] + "\n")
    return "".join(kept)


def put_section(text: str, section: str, begin: str = OPTIMAL_BEGIN,
                end: str = OPTIMAL_END) -> str:
    """``text`` with its section between ``begin`` and ``end`` replaced by ``section``
    (markers included), or ``section`` appended after a blank line when there is none."""
    b, e = text.find(begin), text.find(end)
    if b >= 0 and e > b:
        return text[:b] + section.rstrip("\n") + text[e + len(end):]
    return text + ("\n" if text and not text.endswith("\n") else "") \
        + ("\n" if text else "") + section
