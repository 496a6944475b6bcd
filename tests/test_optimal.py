"""CMA-ES optimum per saccade (eyesim/optimal.py) against independent evaluations.

Every reward below that the tests compare with is recomputed here with ``SaccadeTask.step``
(or recorded by a spy around it), not taken from the optimiser's own bookkeeping.
"""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from agents import optimal as optimal_cli
from eyesim import optimal, testsets
from eyesim.env import SaccadeConfig, SaccadeTask

CONF = str(Path(__file__).resolve().parent.parent / "conf")
PRIMARY = (np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.zeros(3))
TINY_TRAIN = [
    "train.episodes=1024", "train.batch_envs=128", "train.eval_every=512",
    "train.learning_starts=256", "train.random_episodes=256", "eval.enabled=false",
    "record.enabled=false", "train.progress=false",
]


@pytest.fixture(scope="module")
def task():
    # eq. 6's linear k map (SaccadeConfig's default is now make train's log map): the budgets
    # below were sized for it; with the log map CMA-ES at budget 800 stops short of the
    # hand-tuned 15 deg saccade (-0.223 against -0.200)
    t = SaccadeTask(SaccadeConfig(k_scale="linear"))
    yield t
    t.rollout.close()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A tiny training run (about 10 s): checkpoint.pt with the trained agent and config."""
    from agents.train import train

    d = tmp_path_factory.mktemp("run")
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("config", overrides=TINY_TRAIN)
    train(cfg, d)
    return d


class SpyTask:
    """Wraps a SaccadeTask and records every batched ``step`` call (actions, rewards)."""

    def __init__(self, task):
        self.task = task
        self.act_dim = task.act_dim
        self.calls = []

    def step(self, action, quat0, omega0, u0_deg, goal_deg):
        res = self.task.step(action, quat0, omega0, u0_deg, goal_deg)
        self.calls.append((np.array(action), res.reward.copy()))
        return res

    def command_settled(self, *args, **kw):
        return self.task.command_settled(*args, **kw)


def hand_tuned_action(task, amplitude_deg=15.0):
    """Matched pulse-step of a horizontal saccade from primary (B 120/s, k (17.7, 5, 5)/s)."""
    B = np.full((1, 3), 120.0)
    D = np.array([[amplitude_deg / 1.46, 0.0, 0.0]])
    k = np.array([[17.7, 5.0, 5.0]])
    return task.params_to_action(B, D, k)


def step_one(task, action, goal, start=PRIMARY):
    q, w, u = start
    return task.step(np.atleast_2d(action), q[None], w[None], u[None],
                     np.asarray(goal, float)[None])


# ---------------------------------------------------------------------------- one saccade


def test_optimum_at_least_as_good_as_hand_tuned_matched_pulse_step(task):
    goal = (0.0, 15.0)  # 15 deg leftward
    hand = step_one(task, hand_tuned_action(task), goal)
    # the hand-tuned command is a good saccade: on target, no real overshoot
    assert hand.metrics["accuracy_error_deg"][0] < 0.2
    assert hand.metrics["overshoot_pct"][0] < 2.0
    opt = optimal.optimise(task, *PRIMARY, goal, optimal.CMAConfig(budget=800, seed=0))
    assert opt.reward >= hand.reward[0]
    # the reported optimum is a real saccade: re-simulated, it gives the same reward and costs
    again = step_one(task, opt.action, goal)
    assert again.reward[0] == pytest.approx(opt.reward, abs=1e-12)
    for name, value in opt.costs.items():
        assert again.costs[name][0] == pytest.approx(value, rel=1e-9, abs=1e-15)
    assert opt.n_evaluations <= 800
    assert np.all(np.abs(opt.action) <= 1.0)


def test_reproducible_under_seed_and_never_below_first_generation(task):
    start = (np.array([0.99, 0.0, 0.1, -0.05]) / np.linalg.norm([0.99, 0.0, 0.1, -0.05]),
             np.zeros(3), np.array([-5.0, 3.0, -2.0]))
    goal = (-8.0, 12.0)
    cfg = optimal.CMAConfig(budget=240, popsize=12, seed=5)
    spies = [SpyTask(task) for _ in range(3)]
    runs = [optimal.optimise(spy, *start, goal, cfg) for spy in spies[:2]]
    other = optimal.optimise(spies[2], *start, goal, optimal.CMAConfig(budget=240, popsize=12,
                                                                        seed=6))
    a, b = runs
    # exact: the same optimisation twice in one process (same batches, same seed)
    np.testing.assert_array_equal(a.action, b.action)
    assert a.reward == b.reward
    np.testing.assert_array_equal(a.history["best"], b.history["best"])
    assert not np.array_equal(a.action, other.action)

    calls = spies[0].calls
    # one batched rollout per generation, of the population size, inside the bounds
    assert [len(r) for _, r in calls] == [12] * 20
    assert all(np.all(np.abs(x) <= 1.0) for x, _ in calls)
    assert a.n_evaluations == sum(len(r) for _, r in calls) == 240
    # never worse than the best member of its first generation; the best of all evaluations
    assert a.reward >= np.max(calls[0][1])
    assert a.first_generation_best == np.max(calls[0][1])
    assert a.reward == max(np.max(r) for _, r in calls)
    best = np.maximum.accumulate([np.max(r) for _, r in calls])
    np.testing.assert_array_equal(a.history["best"], best)


def test_ipop_restarts_grow_the_population_within_the_budget(task):
    # tolfun so loose that every run stops after one generation; 5 restarts are allowed but
    # after 6 + 12 + 24 + 48 = 90 evaluations a population of 96 no longer fits the budget
    # (settled_only off: its penalty on unsettled candidates would widen the reward span)
    cfg = optimal.CMAConfig(budget=100, popsize=6, restarts=5, tolfun=1e3, seed=1,
                            settled_only=False)
    spy = SpyTask(task)
    opt = optimal.optimise(spy, *PRIMARY, (5.0, 5.0), cfg)
    sizes = [len(r) for _, r in spy.calls]
    assert sizes == [r["popsize"] for r in opt.runs] == [6, 12, 24, 48]
    assert opt.n_evaluations == 90
    assert opt.reward == max(np.max(r) for _, r in spy.calls)


def test_a_search_stopped_by_its_budget_is_flagged_and_one_stopped_by_its_tolerance_is_not(task):
    # 2 generations of 6: the budget stops the only run; whether it was still improving is
    # read off its history (the best's rise over the last quarter of the evaluations)
    spy = SpyTask(task)
    short = optimal.optimise(spy, *PRIMARY, (5.0, 5.0),
                             optimal.CMAConfig(budget=12, popsize=6, restarts=0, seed=1))
    assert [list(r["stop"]) for r in short.runs] == [["budget"]]
    r = short.reward
    rising = {**short.history, "evaluations": np.array([6, 12]),
              "best": np.array([r - 0.01 * abs(r) - 0.01, r])}
    flat = {**rising, "best": np.array([r - 1e-4 * abs(r), r])}
    short = replace(short, history=rising)
    assert short.budget_limited
    assert not replace(short, history=flat).budget_limited  # under STILL_IMPROVING: at rest
    # tolfun so loose that the first run stops by it after one generation; the restart's
    # population of 12 does not fit what is left, so the best is the tolerance-stopped run's
    loose = optimal.optimise(spy, *PRIMARY, (5.0, 5.0),
                             optimal.CMAConfig(budget=12, popsize=6, restarts=1, tolfun=1e3,
                                               seed=1, settled_only=False))
    assert loose.best_run == 0 and "budget" not in loose.runs[0]["stop"]
    assert not loose.budget_limited
    saccades = optimal.primary_set([(5.0, 5.0)], "o5")
    comp = optimal.Comparison(saccades, short.result, short.result, [short])
    s = comp.summary()
    assert s["n_budget_limited"] == 1 and s["budget_limited"] == saccades.names
    doc = {"settings": {**asdict(optimal.OptimalConfig()), "chain_seed": 2024,
                        "horizon_s": 0.8, "n_chained": 0},
           "summary": s, "saccades": comp.records()}
    text = optimal.report_section(doc)
    assert "stopped by the budget while still improving" in text
    assert "stopped at the budget" in text  # the saccade's own row

def test_start_is_injected_so_optimum_never_below_it(task):
    goal = (0.0, 15.0)
    x0 = hand_tuned_action(task)[0]
    spy = SpyTask(task)
    opt = optimal.optimise(spy, *PRIMARY, goal, optimal.CMAConfig(budget=12, popsize=12), x0=x0)
    np.testing.assert_allclose(spy.calls[0][0][0], x0)
    assert opt.reward >= step_one(task, x0, goal).reward[0]


class RuleTask(SpyTask):
    """A SpyTask whose "settled" rule is a test's own: settled iff sign * action[0] > 0."""

    sign = -1.0

    def step(self, action, *start):
        self.last_action = np.array(action)
        return super().step(action, *start)

    def command_settled(self, u0_deg, B, D, k):
        return self.sign * self.last_action[:, 0] > 0


def test_settled_only_ranks_unsettled_saccades_below_every_settled_one(task):
    goal = (10.0, -5.0)
    cfg = optimal.CMAConfig(budget=240, popsize=12, seed=2)
    free = optimal.optimise(SpyTask(task), *PRIMARY, goal,
                            optimal.CMAConfig(budget=240, popsize=12, seed=2,
                                              settled_only=False))
    spy = RuleTask(task)
    spy.sign = -np.sign(free.action[0])  # the rule forbids the side the free optimum lies on
    assert spy.sign != 0
    opt = optimal.optimise(spy, *PRIMARY, goal, cfg)
    assert opt.settled and spy.sign * opt.action[0] > 0
    allowed = [r[spy.sign * x[:, 0] > 0] for x, r in spy.calls]
    assert opt.reward == max(np.max(r) for r in allowed if len(r))


def test_without_any_settled_saccade_the_best_is_kept_and_flagged(task):
    class NeverSettled(RuleTask):
        def command_settled(self, u0_deg, B, D, k):
            return np.zeros(len(self.last_action), dtype=bool)

    spy = NeverSettled(task)
    opt = optimal.optimise(spy, *PRIMARY, (5.0, 5.0), optimal.CMAConfig(budget=48, popsize=12))
    assert not opt.settled
    assert opt.reward == max(np.max(r) for _, r in spy.calls)


def test_command_settled_is_the_rule_on_the_closed_form_command(task):
    """Eq. 4 at the horizon's end: a fast pulse has reached D; k far below B still overshoots."""
    from eyesim import pulse

    u0 = np.zeros((2, 3))
    B = np.array([[60.0] * 3, [8.0] * 3])
    k = np.array([[10.0] * 3, [1.0] * 3])
    D = np.full((2, 3), 15.0)
    resid = np.abs(pulse.pulse_step(task.t[-1], u0, B, D, k) - D).max(axis=1)
    assert resid[0] < 1e-6 and resid[1] > 1.0
    assert task.command_settled(u0, B, D, k).tolist() == [True, False]


def test_bad_cma_config_is_rejected():
    with pytest.raises(ValueError, match="budget"):
        optimal.CMAConfig(budget=5, popsize=12)
    with pytest.raises(ValueError, match="restart_mode"):
        optimal.CMAConfig(restart_mode="bipop")


# --------------------------------------------------------------------- policy vs optimum


@pytest.mark.slow
def test_untrained_policy_has_larger_gap_than_trained(run_dir):
    env_cfg, policy, untrained, _ = optimal_cli.load_policies(run_dir)
    task = SaccadeTask(env_cfg)
    saccades = optimal.SaccadeSet.concatenate([
        optimal.primary_set([(0.0, 15.0), (10.0, 10.0)], "primary"),
        optimal.chained_set(policy, task, 2, seed=2024),
    ])
    comp = optimal.compare(task, saccades, policy, untrained,
                           optimal.CMAConfig(budget=600, seed=0))
    s = comp.summary()
    assert s["gap_untrained"] > s["gap"]
    assert 0 <= s["gap_fraction"] < 1
    # rewards recomputed independently from the same starts
    obs = task.observation(saccades.quat0, saccades.u0_deg, saccades.goal_deg)
    r_pol = task.step(policy(obs), saccades.quat0, saccades.omega0, saccades.u0_deg,
                      saccades.goal_deg).reward
    np.testing.assert_allclose(comp.policy.reward, r_pol)
    np.testing.assert_allclose(comp.gap, comp.optimum_reward - r_pol)
    # the first chained start is primary position, the second where the policy's first ended
    first, _ = testsets.chained(policy, task, n_saccades=2, seed=2024)
    np.testing.assert_allclose(saccades.goal_deg[2:], first.goal_deg)
    # exact: chained_set runs this very testsets.chained call (one chain, same batches)
    np.testing.assert_array_equal(saccades.quat0[3], first.trajectory.quat[0, -1])
    # (same saccades; the float32 actor's last bits depend on the batch size)
    np.testing.assert_allclose(r_pol[2:], first.reward, rtol=1e-5)
    task.rollout.close()


def test_negative_gap_is_flagged_not_hidden(task):
    goal = (0.0, 15.0)
    hand = hand_tuned_action(task)

    def policy(obs):
        return np.repeat(hand, len(obs), axis=0)

    def untrained(obs):
        return np.zeros((len(obs), 9))

    saccades = optimal.primary_set([goal], "h15")
    # one generation of four around the centre cannot find a 15 deg saccade
    comp = optimal.compare(task, saccades, policy, untrained,
                           optimal.CMAConfig(budget=4, popsize=4, seed=0))
    r_hand = step_one(task, hand, goal).reward[0]
    assert comp.gap[0] == pytest.approx(comp.optima[0].reward - r_hand)
    assert comp.gap[0] < 0
    assert comp.not_converged.tolist() == [True]
    s = comp.summary()
    assert s["n_not_converged"] == 1 and s["gap"] < 0
    doc = {"settings": {**asdict(optimal.OptimalConfig()), "chain_seed": 2024,
                        "horizon_s": 0.8, "n_chained": 0},
           "summary": s, "saccades": comp.records()}
    text = optimal.report_section(doc)
    assert "did not converge on 1 saccade" in text
    assert "optimiser not converged" in text
    assert f"{s['gap']:.4f}" in text  # the negative gap is printed as it is


# --------------------------------------------------------------------------------- CLI


def test_cli_writes_json_and_report_section(run_dir):
    report = run_dir / "report.md"
    report.write_text("# Run report\n\nother section\n\n" + optimal.REPORT_BEGIN
                      + "\nstale\n" + optimal.REPORT_END + "\n\n## after\n")
    rc = optimal_cli.main([f"run_dir={run_dir}", "n_chained=2", "cma.budget=24",
                       "fig11_vertical_deg=[-10,0,10]", "progress=false"])
    assert rc == 0
    doc = json.loads((run_dir / "optimal.json").read_text(),
                     parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    recs = doc["saccades"]
    assert len(recs) == 6 + 2
    assert doc["summary"]["reward_optimum"] == pytest.approx(
        np.mean([r["reward_optimum"] for r in recs]))
    assert doc["summary"]["gap"] == pytest.approx(np.mean([r["gap"] for r in recs]))
    for r in recs:
        assert r["gap"] == pytest.approx(r["reward_optimum"] - r["reward_policy"])
        assert r["not_converged"] == (r["gap"] < 0)
        assert set(r["costs"]["optimum"]) == {"accuracy", "energy", "duration", "force",
                                              "overshoot"}
    # the Fig. 7 records are the trained policy's own saccades from primary position, scored
    # (as the optimum is) at twice the run's horizon
    env_cfg, policy, _, _ = optimal_cli.load_policies(run_dir)
    assert doc["settings"]["train_horizon_s"] == env_cfg.horizon_s
    assert doc["settings"]["horizon_s"] == pytest.approx(2 * env_cfg.horizon_s)
    task = SaccadeTask(replace(env_cfg, horizon_s=doc["settings"]["horizon_s"]))
    res, _ = testsets.from_primary(policy, task, testsets.FIG7_GOALS)
    # the CLI scored these 3 in a batch of 8, this in a batch of 3: the float32 actor's last
    # bits depend on the batch size (1e-7 relative on the action, seen as 1.2e-6 on a reward)
    np.testing.assert_allclose([r["reward_policy"] for r in recs[:3]], res.reward, rtol=1e-5)
    task.rollout.close()
    props = doc["properties"]
    assert props["optimum"]["listing"]["n_saccades"] == 8 + 3
    assert len(props["optimum"]["cross_coupling"]["vertical_deg"]) == 3
    assert "vmax" in props["optimum"]["main_sequence"]
    for who in ("optimum", "policy"):  # S of each, from the same figures as evaluate's
        hl = props[who]["human_likeness"]
        assert hl["score"] == pytest.approx(sum(hl["terms"].values()))
        assert hl["values"]["c_deg"] == pytest.approx(props[who]["main_sequence"]["c"],
                                                      nan_ok=True)

    text = report.read_text()
    assert text.startswith("# Run report\n\nother section\n\n")
    assert text.rstrip().endswith("## after")
    assert "stale" not in text
    assert text.count(optimal.REPORT_BEGIN) == text.count(optimal.REPORT_END) == 1
    assert "Policy against the reward's optimum" in text


def test_report_section_is_appended_then_replaced(tmp_path):
    path = tmp_path / "report.md"
    path.write_text("# evaluate's report\n")
    optimal.write_report_section(path, f"{optimal.REPORT_BEGIN}\nfirst\n{optimal.REPORT_END}\n")
    optimal.write_report_section(path, f"{optimal.REPORT_BEGIN}\nsecond\n{optimal.REPORT_END}\n")
    text = path.read_text()
    assert text.startswith("# evaluate's report\n")
    assert "second" in text and "first" not in text
    assert text.count(optimal.REPORT_BEGIN) == 1
    optimal.write_report_section(tmp_path / "new.md", "x\n")
    assert (tmp_path / "new.md").read_text() == "x\n"


def test_cli_rejects_bad_arguments(tmp_path, capsys):
    assert optimal_cli.main(["run_dir=" + str(tmp_path), "bogus=1"]) == 2
    assert optimal_cli.main(["run_dir=" + str(tmp_path)]) == 2  # no checkpoint
    assert "checkpoint" in capsys.readouterr().err
    assert optimal_cli.main([]) == 2


def test_a_saccade_s_search_does_not_depend_on_the_others_in_its_batch(task):
    """optimise_many runs every search in one batched rollout per generation; each search
    draws its samples from its own generator, so a saccade's optimum is the one optimise
    gives alone, whatever else is in the batch (cma's default sampler is numpy's global one,
    shared by all searches of a batch and reseeded by each)."""
    cfg = optimal.CMAConfig(budget=48, popsize=6, restarts=0, seed=3)
    goals = [(5.0, 5.0), (-10.0, 0.0), (0.0, 12.0)]
    starts = [(*PRIMARY, g) for g in goals]
    seeds = [[3, i] for i in range(len(goals))]
    many = optimal.optimise_many(task, starts, cfg, seeds=seeds)
    alone = optimal.optimise(task, *starts[1], config=cfg, seed=seeds[1])
    np.testing.assert_array_equal(many[1].action, alone.action)  # same process, same rollout
    assert many[1].reward == alone.reward
    state = np.random.get_state()[1].copy()
    optimal.optimise(task, *starts[0], config=cfg, seed=seeds[0])
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # the global RNG untouched


def test_optimise_many_reports_its_budget_as_it_goes(task):
    """on_evaluations (make optimal's progress bar) is called once per generation and its
    counts add up to the whole budget of every search, also when a search stops early."""
    cfg = optimal.CMAConfig(budget=60, popsize=6, restarts=0, tolfun=1e3, seed=1)  # stops soon
    starts = [(*PRIMARY, g) for g in [(5.0, 0.0), (0.0, -8.0)]]
    calls = []
    optima = optimal.optimise_many(task, starts, cfg, on_evaluations=calls.append)
    assert sum(calls) == len(starts) * cfg.budget
    assert any(o.n_evaluations < cfg.budget for o in optima)  # the early stop is counted too
    assert len(calls) == max(len(o.history["evaluations"]) for o in optima)
    assert all(c > 0 for c in calls)


def test_compare_s_progress_bar_counts_evaluations(task, capsys):
    """make optimal's bar moves per generation and ends at every search's whole budget."""
    def zeros(obs):
        return np.zeros((len(obs), 9))

    saccades = optimal.primary_set([(5.0, 0.0), (0.0, 5.0)], "p")
    optimal.compare(task, saccades, zeros, zeros,
                    optimal.CMAConfig(budget=24, popsize=4, restarts=0, seed=0), progress=True)
    out = capsys.readouterr().out
    assert "optimal (2 saccades)" in out and "100%" in out and "eval/s" in out
