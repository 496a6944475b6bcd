"""The five costs of the paper (eqs. 8-12) and the reward (eq. 7) against independent computations.

Expected values are worked out here by hand (known vectors, hand-made tensions, constructed
traces), by numerical quadrature of a numerically differentiated command (scipy), or typed in
from the paper / plant.md (weights 100, 1e-6, 1, 2, 1 for accuracy, energy, duration, force,
overshoot; beta = 0.6 1/s; antagonist pairs MR/LR, SO/IR, SR/IO).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import simpson
from scipy.spatial.transform import Rotation

from eyesim import pulse, reward
from eyesim.plant import describe, load_model
from eyesim.trajectory import Trajectory

STRINGS = describe(load_model()).strings

# The paper's weights (section "Reward"), typed in: accuracy, energy, duration, force, overshoot.
PAPER_WEIGHTS = {"accuracy": 100.0, "energy": 1e-6, "duration": 1.0, "force": 2.0,
                 "overshoot": 1.0}
PAPER_BETA = 0.6  # 1/s, eq. 10
# Antagonist string pairs of the three motors (docs/reference/plant.md), by name.
PAIRS = (("MR", "LR"), ("SO", "IR"), ("SR", "IO"))


# ------------------------------------------------------------------------------ accuracy (8)
def test_accuracy_known_vectors_ignores_torsion():
    final = np.array([[0.0, 0.10, -0.20], [0.3, 0.10, -0.20], [-0.5, 0.0, 0.0]])
    goal = np.array([[0.15, -0.10], [0.15, -0.10], [0.03, 0.04]])
    # (0.10 - 0.15)^2 + (-0.20 + 0.10)^2 = 0.0025 + 0.01; torsion (x) must not matter;
    # the third is a 3-4-5 triangle scaled by 0.01: 0.05^2
    expected = np.array([0.0125, 0.0125, 0.0025])
    np.testing.assert_allclose(reward.accuracy_cost(final, goal), expected, rtol=1e-12)


def test_accuracy_is_in_rad_squared():
    # 1 deg of yaw error is (pi/180)^2 rad^2 when the caller passes radians
    final = np.radians([[0.0, 0.0, 11.0]])
    goal = np.radians([[0.0, 10.0]])
    np.testing.assert_allclose(reward.accuracy_cost(final, goal), (math.pi / 180) ** 2)


# -------------------------------------------------------------------------------- energy (9)
def _energy_by_quadrature(u0, B, D, k, t_d, n=200_001):
    """int_0^t_d sum_m (du_m/dt)^2 dt from samples of u(t) and finite differences."""
    if t_d == 0:
        return 0.0
    t = np.linspace(0.0, t_d, n)
    u = pulse.pulse_step(t, u0, B, D, k)  # (T, M) deg
    du = np.gradient(u, t, axis=0, edge_order=2)  # deg/s
    return float(simpson(np.sum(du**2, axis=-1), x=t))


ENERGY_CASES = [
    # u0 (deg, H R L), B (1/s), D (deg), k (1/s), t_d (s)
    ((0.0, 0.0, 0.0), (120.0, 120.0, 120.0), (10.27, 0.0, 0.0), (17.7, 17.7, 17.7), 0.053),
    ((5.0, -3.0, 2.0), (150.0, 40.0, 80.0), (-20.0, 8.0, 12.0), (25.0, 5.0, 1.0), 0.4),
    ((-10.0, 4.0, -4.0), (20.0, 60.0, 100.0), (15.0, -6.0, 6.0), (3.0, 17.0, 9.0), 0.8),
    ((1.0, 2.0, 3.0), (1.0, 2.0, 150.0), (30.0, -30.0, 0.0), (1.0, 25.0, 12.0), 0.25),
]


def test_energy_matches_quadrature_of_numerical_derivative():
    u0, B, D, k, t_d = (np.array([c[i] for c in ENERGY_CASES]) for i in range(5))
    got = reward.energy_cost(u0, B, D, k, t_d)
    expected = [_energy_by_quadrature(*c) for c in ENERGY_CASES]
    assert got.shape == (len(ENERGY_CASES),)
    np.testing.assert_allclose(got, expected, rtol=1e-6)


def test_energy_zero_duration_and_unit():
    u0, B, D, k = np.zeros((1, 3)), np.full((1, 3), 100.0), [[10.0, 5.0, -5.0]], [[10.0] * 3]
    np.testing.assert_allclose(reward.energy_cost(u0, B, D, k, [0.0]), 0.0, atol=1e-12)
    # deg in -> deg^2/s out: the same command in rad costs (pi/180)^2 as much
    e_deg = reward.energy_cost(u0, B, D, k, [0.3])
    e_rad = reward.energy_cost(u0, B, np.radians(D), k, [0.3])
    np.testing.assert_allclose(e_rad, e_deg * (math.pi / 180) ** 2, rtol=1e-12)


# ------------------------------------------------------------------------------ duration (10)
def test_duration_formula_at_known_settling_times():
    t_d = np.array([0.0, 0.5, 1.0, 0.41, 10.0])
    # 1 - 1/(1 + 0.6 t): 0, 1 - 1/1.3, 1 - 1/1.6, 1 - 1/1.246, 1 - 1/7
    expected = np.array([0.0, 0.3 / 1.3, 0.6 / 1.6, 0.246 / 1.246, 6.0 / 7.0])
    np.testing.assert_allclose(reward.duration_cost(t_d, beta=PAPER_BETA), expected, rtol=1e-12)
    # the default discount rate is the paper's 0.6 1/s
    np.testing.assert_allclose(reward.duration_cost(t_d), expected, rtol=1e-12)
    assert reward.RewardWeights().beta == PAPER_BETA
    # another beta changes it: 1 - 1/(1 + 2 * 0.5) = 0.5
    np.testing.assert_allclose(reward.duration_cost(0.5, beta=2.0), 0.5)


# --------------------------------------------------------------------------------- force (11)
def test_force_on_hand_made_tensions():
    assert STRINGS == ("MR", "LR", "SO", "IR", "SR", "IO")  # the layout the vectors below use
    tension = {"MR": 3.0, "LR": 1.0, "SO": 2.0, "IR": 2.5, "SR": 1.0, "IO": 4.0}
    vec = np.array([tension[s] for s in STRINGS])
    # (3 - 1)^2 + (2 - 2.5)^2 + (1 - 4)^2 = 4 + 0.25 + 9
    np.testing.assert_allclose(reward.force_cost(vec), 13.25)
    # a batch: the balanced rest state costs nothing; swapping within a pair changes nothing;
    # swapping across pairs does
    rest = np.array([2.4, 2.4, 1.8, 1.8, 1.8, 1.8])
    swapped = np.array([tension[s] for s in ("LR", "MR", "IR", "SO", "IO", "SR")])
    across = np.array([tension[s] for s in ("MR", "SO", "LR", "IR", "SR", "IO")])
    by_name = dict(zip(STRINGS, across, strict=True))
    expected_across = sum((by_name[a] - by_name[b]) ** 2 for a, b in PAIRS)
    got = reward.force_cost(np.stack([vec, rest, swapped, across]))
    np.testing.assert_allclose(got, [13.25, 0.0, 13.25, expected_across], atol=1e-12)
    assert expected_across != pytest.approx(13.25)


# ----------------------------------------------------------------------------- overshoot (12)
def _trace(v0, waypoints, per_segment=50):
    """Piecewise-linear rotation-vector trace from v0 through v0 + waypoints (T, 3).

    Every waypoint is a sample (``per_segment`` samples per segment).
    """
    pts = np.vstack([np.zeros(3), waypoints]) + np.asarray(v0)
    s = np.linspace(0.0, len(pts) - 1, per_segment * (len(pts) - 1) + 1)
    return np.stack([np.interp(s, np.arange(len(pts)), pts[:, j]) for j in range(3)], axis=-1)


def test_overshoot_on_constructed_traces():
    v0 = np.array([0.01, 0.10, -0.05])  # the displacement is measured from the start
    d = np.array([0.0, 0.6, 0.8])  # unit direction in the y-z plane
    a = 0.2
    traces = [
        _trace(v0, [1.2 * a * d, 1.0 * a * d]),  # 20% past the target, then back
        _trace(v0, [0.5 * a * d, 1.0 * a * d]),  # monotone: no overshoot
        # sideways excursion: |(1, 0.5)| a at the corner against a final of a
        _trace(v0, [a * d + 0.5 * a * np.array([0.0, -0.8, 0.6]), a * d]),
        _trace(v0, [1.05 * a * d, 0.9 * a * d, 1.0 * a * d]),  # peak 1.05, dip, back
    ]
    expected = [0.2, 0.0, math.hypot(1.0, 0.5) - 1.0, 0.05]
    got = [float(reward.overshoot_cost(tr)) for tr in traces]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    # batched (N, T, 3) gives the same per trace
    batch = np.stack([traces[0], traces[1], traces[2]])
    np.testing.assert_allclose(reward.overshoot_cost(batch), expected[:3], rtol=1e-9, atol=1e-12)


def test_overshoot_of_no_movement_is_zero():
    still = np.tile([0.0, 0.1, 0.2], (50, 1))[None]
    np.testing.assert_allclose(reward.overshoot_cost(still), [0.0])


# ------------------------------------------------------------------------ reward (7), weights
def test_total_reward_uses_paper_weights():
    w = reward.RewardWeights()
    for name, lam in PAPER_WEIGHTS.items():  # one unit of one cost reads back its weight
        costs = {n: np.array([1.0 if n == name else 0.0]) for n in PAPER_WEIGHTS}
        np.testing.assert_allclose(reward.total_reward(costs, w), [-lam], rtol=1e-12)
    costs = {
        "accuracy": np.array([1e-4, 0.0]),
        "energy": np.array([4e4, 1e5]),
        "duration": np.array([0.2, 0.05]),
        "force": np.array([0.06, 0.5]),
        "overshoot": np.array([0.005, 0.0]),
    }
    expected = [
        -(100 * 1e-4 + 1e-6 * 4e4 + 1 * 0.2 + 2 * 0.06 + 1 * 0.005),
        -(100 * 0.0 + 1e-6 * 1e5 + 1 * 0.05 + 2 * 0.5 + 1 * 0.0),
    ]
    np.testing.assert_allclose(reward.total_reward(costs, w), expected, rtol=1e-12)


def test_zero_weight_removes_a_term():
    costs = {n: np.array([1.0]) for n in PAPER_WEIGHTS}
    r = reward.total_reward(costs, reward.RewardWeights(lambda_f=0.0))
    np.testing.assert_allclose(r, [-(100 + 1e-6 + 1 + 0 + 1)], rtol=1e-12)


@pytest.mark.parametrize(
    "name", ["lambda_a", "lambda_e", "lambda_d", "lambda_f", "lambda_o", "beta"]
)
@pytest.mark.parametrize("bad", [-1.0, -1e-9, float("nan")])
def test_bad_weight_raises_naming_it(name, bad):
    with pytest.raises(ValueError, match=name):
        reward.RewardWeights(**{name: bad})


# ------------------------------------------------------------------- all costs of a trajectory
def test_saccade_costs_of_a_synthetic_trajectory():
    """saccade_costs on a made-up trajectory equals the five terms computed independently."""
    T = 401
    t = np.arange(T) * 1e-3
    # a first-order approach to (r_y, r_z) = (-0.05, 0.2) rad with a little torsion
    target = np.array([0.01, -0.05, 0.2])
    s = 1.0 - np.exp(-t / 0.03)
    rv = s[:, None] * target  # (T, 3) rad
    quat = Rotation.from_rotvec(rv).as_quat(scalar_first=True)[None]
    tension = np.tile([2.0, 2.8, 1.5, 2.1, 1.7, 1.9], (1, T, 1))
    traj = Trajectory(
        t=t, quat=quat, omega=np.zeros((1, T, 3)), u=np.zeros((1, T, 3)),
        length=np.zeros((1, T, 6)), tension=tension,
    )
    goal = np.array([[-0.04, 0.21]])
    u0, B, D, k = np.zeros((1, 3)), np.full((1, 3), 90.0), [[8.0, -2.0, 3.0]], [[17.7, 5, 5]]
    got = reward.saccade_costs(traj, goal, u0, B, D, k, beta=PAPER_BETA)
    # 95% settling by the backward-scan rule: the first sample after the last outside the band
    a = np.linalg.norm(rv - rv[0], axis=-1)
    outside = np.flatnonzero(np.abs(a - a[-1]) > 0.05 * a[-1])
    t_d = t[outside[-1] + 1]
    assert 0.08 < t_d < 0.1  # 3 time constants of 30 ms
    final = rv[-1]
    expected = {
        "accuracy": (final[1] + 0.04) ** 2 + (final[2] - 0.21) ** 2,
        "energy": _energy_by_quadrature(u0[0], B[0], np.array(D[0]), np.array(k[0]), t_d),
        "duration": 1.0 - 1.0 / (1.0 + PAPER_BETA * t_d),
        "force": (2.0 - 2.8) ** 2 + (1.5 - 2.1) ** 2 + (1.7 - 1.9) ** 2,
        "overshoot": 0.0,
    }
    assert set(got) == set(expected)
    for name, value in expected.items():
        np.testing.assert_allclose(got[name], [value], rtol=1e-6, atol=1e-12, err_msg=name)
