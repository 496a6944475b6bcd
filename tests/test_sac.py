"""Tests of agents/sac.py against independent answers (known optima, torch.distributions,
quadrature, geometric series, a plain-Python ring buffer)."""

import copy
import dataclasses
import io
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from scipy import integrate

from agents.sac import (
    SAC,
    Actor,
    FlatAdam,
    NonFiniteLossError,
    ReplayBuffer,
    SACConfig,
    ScalarAdam,
    squashed_gaussian_log_prob,
)

torch.set_num_threads(1)

OBS, ACT = 8, 9


def random_buffer(n=2000, seed=0, capacity=None, rew=None, done=1.0):
    rng = np.random.default_rng(seed)
    buf = ReplayBuffer(capacity or n, OBS, ACT)
    buf.add_batch(rng.uniform(-1, 1, (n, OBS)), rng.uniform(-1, 1, (n, ACT)),
                  rng.normal(0, 0.1, n) if rew is None else np.full(n, rew),
                  rng.uniform(-1, 1, (n, OBS)), np.full(n, done))
    return buf


def train(agent, buf, n):
    return [agent.update(buf.sample(agent.config.batch_size, agent.generator)) for _ in range(n)]


# ----------------------------------------------------------------------------- learning


def bandit_optimum(obs):
    """Known best action of the test bandit, inside the box [-1, 1]^3."""
    o0, o1 = obs[:, 0], obs[:, 1]
    return np.stack([0.5 * o0 + 0.2, -0.6 * o1, 0.4 * o0 * o1 - 0.3], axis=1)


def test_finds_optimum_of_contextual_bandit():
    """reward = -|a - f(obs)|^2: the deterministic policy must reach f on held-out contexts."""
    rng = np.random.default_rng(1)
    agent = SAC(2, 3, SACConfig(seed=1))  # the defaults
    buf = ReplayBuffer(50_000, 2, 3)

    def collect(n, random_actions=False):
        obs = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        act = rng.uniform(-1, 1, (n, 3)) if random_actions else agent.act(obs)
        rew = -np.sum((act - bandit_optimum(obs)) ** 2, axis=1)
        buf.add_batch(obs, act, rew, obs, np.ones(n))

    collect(2000, random_actions=True)
    for _ in range(1500):
        collect(8)
        agent.update(buf.sample(256, agent.generator), return_info=False)

    test_obs = np.random.default_rng(99).uniform(-0.9, 0.9, (500, 2)).astype(np.float32)
    err = np.abs(agent.act(test_obs, deterministic=True) - bandit_optimum(test_obs))
    assert err.mean() < 0.04, err.mean()
    assert np.quantile(err, 0.95) < 0.1, np.quantile(err, 0.95)


def test_bootstrapped_critic_reaches_geometric_series():
    """gamma > 0, constant reward r, never done, alpha 0: Q = r / (1 - gamma)."""
    gamma, r = 0.5, 1.0
    cfg = SACConfig(gamma=gamma, tau=0.05, critic_lr=3e-3, autotune=False, init_alpha=0.0,
                    batch_size=128)
    assert cfg.use_target_networks
    agent = SAC(OBS, ACT, cfg)
    infos = train(agent, random_buffer(rew=r, done=0.0), 1000)
    q = np.mean([i["q1_mean"] for i in infos[-50:]]), np.mean([i["q2_mean"] for i in infos[-50:]])
    # The policy's argmax over approximate Q biases the bootstrap up by a few percent.
    assert q == pytest.approx((r / (1 - gamma),) * 2, abs=0.15)


def test_gamma_zero_regresses_immediate_reward():
    """gamma = 0: Q is fitted to E[r | s, a] (here a constant), whatever next_obs says."""
    agent = SAC(OBS, ACT, SACConfig(critic_lr=3e-3, batch_size=128))
    assert agent.targets is None
    infos = train(agent, random_buffer(rew=-0.3, done=0.0), 400)
    assert infos[-1]["q1_mean"] == pytest.approx(-0.3, abs=0.03)
    assert infos[-1]["q2_mean"] == pytest.approx(-0.3, abs=0.03)


def test_fixed_alpha_stays_and_autotune_moves_towards_target_entropy():
    buf = random_buffer()
    fixed = SAC(OBS, ACT, SACConfig(autotune=False, init_alpha=0.05))
    train(fixed, buf, 20)
    assert fixed.alpha == pytest.approx(0.05, rel=1e-6)
    # Initial policy entropy is far above -act_dim, so alpha must fall monotonically (on every
    # update with SAC's schedule; the default delays the actor and alpha to every other one,
    # which tests/test_sac_fast.py checks)
    tuned = SAC(OBS, ACT, SACConfig(alpha_lr=1e-2, actor_delay=1))
    infos = train(tuned, buf, 30)
    assert infos[0]["entropy"] > tuned.target_entropy
    alphas = [i["alpha"] for i in infos]
    assert all(b < a for a, b in zip(alphas, alphas[1:], strict=False))


# ----------------------------------------------------------------------------- log-prob


def test_squashed_log_prob_matches_torch_distributions():
    torch.manual_seed(0)
    mean = torch.randn(1000, ACT, dtype=torch.float64)
    log_std = torch.empty(1000, ACT, dtype=torch.float64).uniform_(-2, 0.5)
    eps = torch.randn(1000, ACT, dtype=torch.float64)
    x = mean + log_std.exp() * eps
    dist = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(mean, log_std.exp()),
        torch.distributions.transforms.TanhTransform(cache_size=1))
    a = torch.tanh(x)
    dist.transforms[0]._cached_x_y = (x, a)  # exact inverse, no atanh round-off
    expected = dist.log_prob(a).sum(-1, keepdim=True)
    got = squashed_gaussian_log_prob(x, eps, log_std)
    assert torch.allclose(got, expected, atol=1e-9)


def test_squashed_log_prob_normalises_and_is_stable():
    """1-D density exp(log pi(a)) integrates to 1 over (-1, 1); finite where naive is not."""
    mean, log_std = 0.7, math.log(0.8)

    def density(a):
        x = math.atanh(a)
        eps = (x - mean) / math.exp(log_std)
        t = torch.tensor([[x]], dtype=torch.float64)
        return math.exp(squashed_gaussian_log_prob(
            t, torch.tensor([[eps]], dtype=torch.float64),
            torch.tensor([[log_std]], dtype=torch.float64)).item())

    total, _ = integrate.quad(density, -1, 1, limit=200)
    assert total == pytest.approx(1.0, abs=1e-6)

    # float32 at |x| = 12: 1 - tanh(x)^2 underflows to 0 in float32, the identity does not.
    x = torch.tensor([[12.0, -12.0]])
    eps, log_std = torch.zeros_like(x), torch.zeros_like(x)
    got = squashed_gaussian_log_prob(x, eps, log_std)
    x64 = x.double()
    ref = (-0.5 * math.log(2 * math.pi) * 2
           - torch.log1p(-torch.tanh(x64) ** 2).sum(-1, keepdim=True))
    assert torch.isfinite(got).all()
    assert got.double().item() == pytest.approx(ref.item(), rel=1e-5)


def test_actor_sample_log_prob_and_deterministic():
    gen = torch.Generator().manual_seed(3)
    actor = Actor(OBS, ACT, generator=gen)
    obs = torch.rand(4000, OBS, generator=gen) * 2 - 1
    a, logp = actor.sample(obs, gen)
    assert a.shape == (4000, ACT) and logp.shape == (4000, 1)
    assert (a.abs() <= 1).all()
    mean, log_std = actor(obs)
    assert (log_std >= actor.log_std_min).all() and (log_std <= actor.log_std_max).all()
    ref = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(mean.double(), log_std.exp().double()),
        torch.distributions.transforms.TanhTransform()).log_prob(a.double().clamp(-1 + 1e-6,
                                                                               1 - 1e-6))
    ok = (a.abs() < 0.999).all(-1)  # atanh round-off of float32 actions near +-1
    assert torch.allclose(logp[ok].double(), ref.sum(-1, keepdim=True)[ok], atol=2e-3)
    # Monte Carlo: the sample mean of tanh(x) is E[tanh(N(mean, std))] per state.
    one = obs[:1].expand(20000, OBS)
    mc = actor.sample(one, gen)[0].mean(0)
    z = torch.randn(200000, ACT, generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    expected = torch.tanh(mean[0].double() + log_std[0].exp().double() * z).mean(0)
    assert torch.allclose(mc.double(), expected, atol=0.02)
    # the same forward of the same batch again: equal to float32 round-off (1e-6 on tanh
    # outputs <= 1), not required bit for bit (a BLAS may pick its kernel by memory alignment)
    assert torch.allclose(actor.deterministic(obs), torch.tanh(mean), rtol=0, atol=1e-6)


def test_flat_adam_matches_torch_adam():
    gen = torch.Generator().manual_seed(0)
    ref = torch.randn(500, generator=gen, requires_grad=True)
    ours = ref.detach().clone()
    ours.grad = torch.zeros_like(ours)
    opt = torch.optim.Adam([ref], lr=0.01, betas=(0.8, 0.99), eps=1e-6, foreach=False)
    flat_adam = FlatAdam(ours, 0.01, betas=(0.8, 0.99), eps=1e-6)
    for k in range(100):
        g = torch.randn(500, generator=gen) * 0.9 ** k
        ref.grad = g.clone()
        ours.grad.copy_(g)
        opt.step()
        flat_adam.step()
    assert torch.allclose(ours, ref.detach(), rtol=1e-6, atol=1e-7)
    state = flat_adam.state_dict()
    again = FlatAdam(torch.zeros(500), 0.01)
    again.load_state_dict(state)
    assert again.t == 100
    assert torch.equal(again.m, flat_adam.m) and torch.equal(again.v, flat_adam.v)


def test_scalar_adam_matches_torch_adam():
    rng = np.random.default_rng(0)
    grads = rng.normal(0, 1, 200) * np.geomspace(10, 1e-3, 200)  # shrinking gradients
    theta = torch.tensor(0.3, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([theta], lr=0.01, betas=(0.8, 0.99), eps=1e-6, foreach=False)
    ours, value = ScalarAdam(0.01, betas=(0.8, 0.99), eps=1e-6), 0.3
    for g in grads:
        theta.grad = torch.tensor(g, dtype=torch.float64)
        opt.step()
        value = ours.step(value, float(g))
        assert value == pytest.approx(theta.item(), abs=1e-12)


# ----------------------------------------------------------------------------- buffer


def test_replay_buffer_ring_order_and_round_trip():
    rng = np.random.default_rng(0)
    cap = 10
    buf = ReplayBuffer(cap, 2, 1)
    reference = []  # plain list model of a ring buffer
    for n in (3, 4, 6, 25, 2):
        obs = rng.normal(size=(n, 2))
        act, rew = rng.normal(size=(n, 1)), rng.normal(size=n)
        buf.add_batch(obs, act, rew, obs + 1, np.zeros(n))
        reference = (reference + list(rew))[-cap:]
    assert len(buf) == cap
    # After 40 rows into 10 slots, the next write goes to row 40 % 10 = 0; rows in age order:
    order = [(buf.pos + i) % cap for i in range(cap)]
    np.testing.assert_allclose(buf.fields.rew[order, 0].numpy(), reference, rtol=1e-6)

    other = ReplayBuffer(cap, 2, 1)
    other.load_state_dict(buf.state_dict())
    assert (other.pos, other.size) == (buf.pos, buf.size)
    assert torch.equal(other.data, buf.data)
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    for b1, b2 in zip(buf.sample(64, g1), other.sample(64, g2), strict=True):
        assert torch.equal(b1, b2)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(cap + 1, 2, 1).load_state_dict(buf.state_dict())


def test_replay_buffer_partial_and_torch_input():
    buf = ReplayBuffer(100, 3, 2)
    obs = torch.arange(15.0).reshape(5, 3)
    buf.add_batch(obs, torch.ones(5, 2), torch.arange(5.0), obs, torch.zeros(5))
    assert len(buf) == 5 and buf.pos == 5
    b = buf.sample(1000, torch.Generator().manual_seed(0))
    assert set(b.rew[:, 0].tolist()) == {0.0, 1.0, 2.0, 3.0, 4.0}  # never an empty row
    assert torch.equal(b.obs, b.next_obs)
    assert torch.equal(b.obs[:, 0], 3 * b.rew[:, 0])  # rows stay whole
    state = buf.state_dict()
    fresh = ReplayBuffer(100, 3, 2)
    fresh.load_state_dict(state)
    buf.add_batch(obs, torch.ones(5, 2), torch.arange(5.0), obs, torch.zeros(5))
    fresh.add_batch(obs, torch.ones(5, 2), torch.arange(5.0), obs, torch.zeros(5))
    assert torch.equal(fresh.data, buf.data)


# ----------------------------------------------------------------------------- reproducibility


@pytest.mark.parametrize("gamma", [0.0, 0.9])
def test_checkpoint_round_trip_is_exact(gamma):
    buf = random_buffer()
    agent = SAC(OBS, ACT, SACConfig(gamma=gamma, seed=7))
    train(agent, buf, 30)
    blob = io.BytesIO()
    torch.save({"agent": agent.state_dict(), "buffer": buf.state_dict()}, blob)
    blob.seek(0)
    saved = torch.load(blob, weights_only=False)

    restored = SAC(OBS, ACT, SACConfig(gamma=gamma, seed=123))  # different init and RNG
    restored.load_state_dict(saved["agent"])
    buf2 = ReplayBuffer(buf.capacity, OBS, ACT)
    buf2.load_state_dict(saved["buffer"])
    assert restored.n_updates == 30

    # exact: the restored agent repeats the same computation (same shapes, same threads, same
    # process), and torch's CPU kernels are deterministic run to run on one machine; this is the
    # within-one-machine reproducibility that resuming promises (other CPUs differ)
    # (assert_equal: exact, and NaN equal to NaN, the report of an update with no actor step)
    for a, b in zip(train(agent, buf, 10), train(restored, buf2, 10), strict=True):
        np.testing.assert_equal(a, b)
    obs = np.zeros((3, OBS), np.float32)
    np.testing.assert_array_equal(agent.act(obs), restored.act(obs))
    rebuilt = SAC.from_state_dict(agent.state_dict())
    np.testing.assert_equal(train(rebuilt, buf, 1), train(agent, buf, 1))


def test_same_seed_same_losses_other_seed_differs():
    buf = random_buffer()
    runs = [train(SAC(OBS, ACT, SACConfig(seed=s)), buf, 15) for s in (4, 4, 5)]
    np.testing.assert_equal(runs[0], runs[1])  # exact: the same computation twice in one process
    assert runs[0][0]["critic_loss"] != runs[2][0]["critic_loss"]
    # the default's actor steps on every other update (the first on the second): from there on
    # every report differs with the seed
    assert all(a["actor_loss"] != c["actor_loss"]
               for a, c in zip(runs[0][1:], runs[2][1:], strict=True))


def test_init_does_not_touch_global_rng():
    torch.manual_seed(0)
    expected = torch.rand(3)
    torch.manual_seed(0)
    agent = SAC(OBS, ACT)
    agent.act(np.zeros(OBS, np.float32))
    assert torch.equal(torch.rand(3), expected)


def test_act_shapes_and_range():
    agent = SAC(OBS, ACT)
    single = agent.act(np.zeros(OBS))
    many = agent.act(np.random.default_rng(0).uniform(-1, 1, (50, OBS)))
    assert single.shape == (ACT,) and many.shape == (50, ACT)
    assert single.dtype == np.float32 and np.all(np.abs(many) <= 1)
    det = agent.act(np.zeros((2, OBS)), deterministic=True)
    # two identical rows of one batched float32 forward: the GEMM kernel may treat a row by its
    # position (SIMD lanes, tail handling), so they agree to float32 round-off (~1e-7 on
    # actions of magnitude <= 1), not bit for bit; 1e-6 is ten times that
    np.testing.assert_allclose(det[0], det[1], rtol=0, atol=1e-6)


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize("field, value", [
    ("gamma", 1.0), ("gamma", -0.1), ("tau", 0.0), ("tau", 1.5),
    ("actor_lr", -1e-3), ("critic_lr", 0.0), ("alpha_lr", float("nan")),
    ("batch_size", 0), ("batch_size", 2.5), ("init_alpha", -0.1),
    ("target_entropy", float("inf")), ("actor_hidden", ()), ("critic1_hidden", (64, 0)),
    ("critic2_hidden", 16), ("log_std_min", 3.0), ("critic_activation", "tanh"),
])
def test_bad_config_raises_naming_field(field, value):
    with pytest.raises(ValueError, match=field):
        SACConfig(**{field: value})


def test_config_accepts_lists_and_resolves_targets():
    cfg = SACConfig(actor_hidden=[16, 16], gamma=0.0)
    assert cfg.actor_hidden == (16, 16) and cfg.use_target_networks is False
    assert SACConfig(gamma=0.99).use_target_networks is True
    assert SACConfig(init_alpha=0.0, autotune=False).init_alpha == 0.0
    with pytest.raises(ValueError, match="init_alpha"):
        SACConfig(init_alpha=0.0, autotune=True)


def test_nan_reward_raises_before_any_step():
    agent = SAC(OBS, ACT)
    buf = random_buffer()
    train(agent, buf, 3)
    before = {k: v.clone() for k, v in agent.critic1.state_dict().items()}
    batch = buf.sample(64, agent.generator)
    batch.rew[5] = float("nan")
    with pytest.raises(FloatingPointError, match="critic_loss.*update 3") as info:
        agent.update(batch)
    assert isinstance(info.value, NonFiniteLossError) and info.value.update == 3
    for k, v in agent.critic1.state_dict().items():
        assert torch.equal(v, before[k])


# ----------------------------------------------------------------------------- textbook step


@pytest.mark.parametrize("gamma", [0.0, 0.9])
def test_update_matches_textbook_sac_step(gamma):
    """One update equals plain-PyTorch SAC (torch.distributions, unfused Adam, no views)."""
    cfg = SACConfig(gamma=gamma, seed=2)
    agent = SAC(OBS, ACT, cfg)
    buf = random_buffer(done=0.0)
    train(agent, buf, 3)  # leave the first-step regime of Adam
    actor, c1, c2 = (copy.deepcopy(m) for m in (agent.actor, agent.critic1, agent.critic2))
    t1, t2 = (copy.deepcopy(m) for m in agent.targets) if gamma else (c1, c2)
    ref_params = [*c1.parameters(), *c2.parameters()]
    opt_c = torch.optim.Adam(ref_params, lr=cfg.critic_lr, foreach=False)
    flat_state = agent.critic_opt.state_dict()  # split it per weight matrix
    offset = 0
    for p in ref_params:
        n = p.numel()
        opt_c.state[p] = {"step": torch.tensor(float(flat_state["t"])), **{
            k: flat_state[a][offset:offset + n].view_as(p).clone()
            for k, a in (("exp_avg", "m"), ("exp_avg_sq", "v"))}}
        offset += n
    gen = torch.Generator().manual_seed(0)
    gen.set_state(agent.generator.get_state())
    alpha = agent.alpha
    log_alpha = torch.tensor(agent.log_alpha, dtype=torch.float64, requires_grad=True)
    opt_alpha = torch.optim.Adam([log_alpha], lr=cfg.alpha_lr, foreach=False)
    opt_alpha.state[log_alpha] = {"step": torch.tensor(float(agent.alpha_opt.t)), **{
        k: torch.tensor(getattr(agent.alpha_opt, a), dtype=torch.float64)
        for k, a in (("exp_avg", "m"), ("exp_avg_sq", "v"))}}
    batch = buf.sample(128, torch.Generator().manual_seed(1))
    obs, act, rew, next_obs, done = (t.clone() for t in batch)

    info = agent.update(batch)

    def policy(o):
        mean, log_std = actor(o)
        base = torch.distributions.Normal(mean, log_std.exp())
        x = base.loc + base.scale * torch.randn(mean.shape, generator=gen)
        a = torch.tanh(x)
        return a, (base.log_prob(x) - torch.log1p(-a.square())).sum(-1, keepdim=True)

    with torch.no_grad():
        y = rew
        if gamma:
            a2, logp2 = policy(next_obs)
            s2 = torch.cat([next_obs, a2], 1)
            y = rew + gamma * (1 - done) * (torch.min(t1(s2), t2(s2)) - alpha * logp2)
    sa = torch.cat([obs, act], 1)
    critic_loss = ((c1(sa) - y) ** 2).mean() + ((c2(sa) - y) ** 2).mean()
    opt_c.zero_grad()
    critic_loss.backward()
    critic_grad = torch.cat([p.grad.reshape(-1) for p in [*c1.parameters(), *c2.parameters()]])
    opt_c.step()
    a, logp = policy(obs)
    sa_pi = torch.cat([obs, a], 1)
    actor_loss = (alpha * logp - torch.min(c1(sa_pi), c2(sa_pi))).mean()
    actor.zero_grad()
    actor_loss.backward()
    actor_grad = torch.cat([p.grad.reshape(-1) for p in actor.parameters()])
    alpha_loss = -(log_alpha * (logp.detach().double() + agent.target_entropy)).mean()
    alpha_loss.backward()
    opt_alpha.step()

    assert info["critic_loss"] == pytest.approx(critic_loss.item(), rel=1e-5)
    assert info["actor_loss"] == pytest.approx(actor_loss.item(), rel=1e-4, abs=1e-6)
    assert torch.allclose(agent.critic_flat.grad, critic_grad, rtol=1e-4, atol=1e-6)
    assert torch.allclose(agent.actor_flat.grad, actor_grad, rtol=1e-3, atol=1e-5)
    assert info["alpha_loss"] == pytest.approx(alpha_loss.item(), rel=1e-5)
    assert agent.log_alpha == pytest.approx(log_alpha.item(), abs=1e-7)
    # The critics after the step equal unfused Adam's, and the views still alias the buffer.
    for p, q in zip([*agent.critic1.parameters(), *agent.critic2.parameters()],
                    [*c1.parameters(), *c2.parameters()], strict=True):
        assert torch.allclose(p, q, atol=1e-6)
    start = agent.critic_flat.data_ptr()
    end = start + agent.critic_flat.numel() * agent.critic_flat.element_size()
    assert all(start <= p.data_ptr() < end for p in agent.critic_params)


def test_update_accepts_flat_reward_and_done():
    """A (B,) reward must not broadcast against (B, 1) Q-values into a (B, B) loss."""
    buf = random_buffer()
    batch = buf.sample(64, torch.Generator().manual_seed(0))
    flat = batch._replace(rew=batch.rew[:, 0].clone(), done=batch.done[:, 0].clone())
    a, b = SAC(OBS, ACT), SAC(OBS, ACT)
    np.testing.assert_equal(a.update(batch), b.update(flat))


def test_scale_learning_rates_scales_every_optimiser_step():
    """A learning-rate scale of 0.5 halves the critics' first Adam step; all rates are set."""
    from agents.sac import SAC, SACConfig

    torch.set_num_threads(1)

    def first_step(scale):  # the paper's plain ReLU critics (not the default's layer norm)
        agent = SAC(3, 2, SACConfig(seed=4, critic_layernorm=False, critic_activation="relu"))
        agent.scale_learning_rates(scale)
        critics = [*agent.critic1.parameters(), *agent.critic2.parameters()]
        before = [p.detach().clone() for p in critics]
        g = torch.Generator().manual_seed(0)
        batch = (torch.rand(32, 3, generator=g), torch.rand(32, 2, generator=g) * 2 - 1,
                 torch.rand(32, 1, generator=g), torch.rand(32, 3, generator=g),
                 torch.ones(32, 1))
        agent.update(batch)
        return agent, [p.detach() - b for p, b in zip(critics, before, strict=True)]

    agent_full, full = first_step(1.0)
    agent_half, half = first_step(0.5)
    for f, h in zip(full, half, strict=True):
        # the critics step first, from the same state: Adam's first step is lr * sign(grad)
        torch.testing.assert_close(h, 0.5 * f, rtol=1e-4, atol=1e-9)
    assert max(float(f.abs().max()) for f in full) > 0
    cfg = agent_half.config
    assert agent_half.actor_opt.lr == pytest.approx(0.5 * cfg.actor_lr)
    assert agent_half.alpha_opt.lr == pytest.approx(0.5 * cfg.alpha_lr)
    assert agent_full.actor_opt.lr == pytest.approx(cfg.actor_lr)


def coordinated_optimum(obs):
    """Best action of the coordinated bandit: a0, a1 must move together (their sum and
    their difference each follow the context, as the R and L pulses do), a2 alone, a3 free."""
    o0, o1 = obs[:, 0], obs[:, 1]
    s, d = 0.5 * o0, 0.3 + 0.2 * o1
    return np.stack([s + d, s - d, -0.5 * o0 * o1], axis=1)


def coordinated_reward(obs, act):
    """A narrow valley along a0 - a1 (weight 25) with a cliff on one side of its floor (a
    penalty 1 for a difference 0.05 below the optimum, like the overshoot past the best
    vertical pulse), a wide one along a0 + a1, and a fourth dimension without effect."""
    opt = coordinated_optimum(obs)
    s, d = 0.5 * (act[:, 0] + act[:, 1]), 0.5 * (act[:, 0] - act[:, 1])
    s_opt, d_opt = 0.5 * (opt[:, 0] + opt[:, 1]), 0.5 * (opt[:, 0] - opt[:, 1])
    cliff = (d < d_opt - 0.05).astype(float)
    return -((s - s_opt) ** 2 + 25.0 * (d - d_opt) ** 2 + (act[:, 2] - opt[:, 2]) ** 2
             + cliff)


def default_sac_config(act_dim: int, **overrides) -> SACConfig:
    """The agent of ``make train`` (SACConfig's defaults since issue 25, written for the
    saccade's 9 action dimensions), its entropy targets scaled to ``act_dim`` (the same nats
    per dimension)."""
    conf = dataclasses.asdict(SACConfig())
    for key in ("target_entropy", "target_entropy_final"):
        if conf[key] is not None:
            conf[key] = conf[key] * act_dim / 9.0
    return SACConfig(**{**conf, **overrides})


@pytest.mark.slow  # a learning run (make test-all, CI)
def test_default_learner_reaches_coordinated_optimum():
    """The default agent and its schedules (as agents.train runs them) on a contextual bandit
    whose optimum needs two action dimensions moved together, next to a cliff."""
    rng = np.random.default_rng(3)
    agent = SAC(2, 4, default_sac_config(4, seed=3))
    buf = ReplayBuffer(50_000, 2, 4)

    def collect(n, random_actions=False):
        obs = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        act = rng.uniform(-1, 1, (n, 4)) if random_actions else agent.act(obs)
        buf.add_batch(obs, act, coordinated_reward(obs, act), obs, np.ones(n))

    collect(2000, random_actions=True)
    n_updates = 3000
    for i in range(n_updates):
        agent.set_progress(i / n_updates, lr_final_fraction=0.1)
        collect(8)
        agent.update(buf.sample(256, agent.generator), return_info=False)

    test_obs = np.random.default_rng(99).uniform(-0.9, 0.9, (500, 2)).astype(np.float32)
    act = agent.act(test_obs, deterministic=True)
    regret = coordinated_reward(test_obs, coordinated_optimum(test_obs)) - \
        coordinated_reward(test_obs, act)
    err = np.abs(act[:, :3] - coordinated_optimum(test_obs))
    # a random policy's regret is about 3 and the cliff alone costs 1: within 0.035 of the
    # optimum on average (seeds 3-5 measured 0.017-0.020; with ReLU critics 0.009-0.010),
    # each dimension within 0.08
    assert regret.mean() < 0.035, regret.mean()
    assert err.mean() < 0.08, err.mean()


def test_set_progress_anneals_target_entropy_and_learning_rates():
    cfg = SACConfig(seed=0, target_entropy=0.0, target_entropy_final=-12.0)
    agent = SAC(2, 3, cfg)
    assert agent.target_entropy == 0.0
    agent.set_progress(0.25, lr_final_fraction=0.2)
    assert agent.target_entropy == pytest.approx(-3.0)
    assert agent.actor_opt.lr == pytest.approx(cfg.actor_lr * 0.8)
    agent.set_progress(2.0)  # clamped to the end
    assert agent.target_entropy == pytest.approx(-12.0)
    fixed = SAC(2, 3, SACConfig(seed=0, target_entropy=None, target_entropy_final=None))
    fixed.set_progress(0.5)
    assert fixed.target_entropy == -3.0  # no schedule: -act_dim throughout
    # the annealed target is part of the checkpoint
    agent.set_progress(0.5)
    clone = SAC.from_state_dict(agent.state_dict())
    assert clone.target_entropy == pytest.approx(-6.0)


def test_target_entropy_end_reaches_the_final_target_early_and_holds_it():
    agent = SAC(2, 3, SACConfig(seed=0, target_entropy=0.0, target_entropy_final=-12.0,
                                target_entropy_end=0.5))
    agent.set_progress(0.25)
    assert agent.target_entropy == pytest.approx(-6.0)  # half way to the end at 0.5
    for p in (0.5, 0.75, 1.0):
        agent.set_progress(p, lr_final_fraction=0.2)
        assert agent.target_entropy == pytest.approx(-12.0)
    assert agent.actor_opt.lr == pytest.approx(SACConfig().actor_lr * 0.2)  # lr: whole run
    for bad in (0.0, -0.1, 1.5, float("nan"), True):
        with pytest.raises(ValueError, match="target_entropy_end"):
            SACConfig(target_entropy_end=bad)


def test_actor_q_mean_ascends_the_average_of_the_twin_critics():
    """With the critics' weights fixed, the actor loss is alpha log pi - Q where Q is the min
    (default) or the mean of the two critics, evaluated at the same sampled actions."""
    obs = torch.rand(64, 2)
    losses = {}
    for mode in ("min", "mean"):
        agent = SAC(2, 3, SACConfig(seed=5, actor_q=mode, autotune=False, init_alpha=0.0,
                                    actor_delay=1))  # the actor steps on this first update
        gen_state = agent.generator.get_state()
        with torch.no_grad():
            a, _ = agent.actor.sample(obs, agent.generator)
            sa = torch.cat([obs, a], 1)
        agent.generator.set_state(gen_state)
        batch = (obs, a, torch.zeros(64, 1), obs, torch.ones(64, 1))
        # the critic step comes first: reproduce its result to know the critics the actor saw
        ref = SAC.from_state_dict(agent.state_dict())
        info = agent.update(batch)
        ref.critic_flat.grad.zero_()
        loss = F.mse_loss(ref.critic1(sa), batch[2]) + F.mse_loss(ref.critic2(sa), batch[2])
        loss.backward()
        ref.critic_opt.step()
        ref_gen = ref.generator
        a_pi, _ = ref.actor.sample(obs, ref_gen)
        sa_pi = torch.cat([obs, a_pi], 1)
        q1p, q2p = ref.critic1(sa_pi), ref.critic2(sa_pi)
        want = torch.min(q1p, q2p) if mode == "min" else 0.5 * (q1p + q2p)
        assert info["q_pi_mean"] == pytest.approx(want.mean().item(), rel=1e-5)
        losses[mode] = info["actor_loss"]
    assert losses["min"] != losses["mean"]


# ----------------------------------------------------------------------------- cost heads


def cost_bandit(obs, act):
    """Three non-negative costs of a contextual bandit, as in the saccade's reward: a large
    one that depends on the state only (the force at the goal), a small one that depends on
    the action (the duration), and a tiny one on another action dimension (the energy)."""
    big = 0.4 + 0.3 * obs[:, 0]
    small = 0.05 * (act[:, 0] - 0.5 * obs[:, 1]) ** 2
    tiny = 0.004 * (1.0 + act[:, 1])
    return np.stack([big, small, tiny], axis=1)


def cost_buffer(n, seed, n_costs=3, obs_dim=2, act_dim=2):
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1, 1, (n, obs_dim)).astype(np.float32)
    act = rng.uniform(-1, 1, (n, act_dim)).astype(np.float32)
    costs = cost_bandit(obs, act)[:, :n_costs]
    buf = ReplayBuffer(n, obs_dim, act_dim, n_costs=n_costs)
    buf.add_batch(obs, act, -np.log(costs.sum(1) + 0.01), obs, np.ones(n), costs)
    return buf


@pytest.mark.slow  # a learning run (make test-all, CI)
def test_cost_heads_critic_learns_each_cost_and_their_transformed_sum():
    """critic_heads=costs: each twin critic's softplus heads regress the per-saccade costs,
    and its Q is -log(sum + cost_eps), the critic target of the total."""
    agent = SAC(2, 2, SACConfig(seed=2, critic_heads="costs", n_costs=3, cost_eps=0.01,
                                critic_layernorm=False, critic_activation="relu"))  # the paper's
    buf = cost_buffer(20_000, 0)
    for _ in range(2500):
        agent.update(buf.sample(256, agent.generator), return_info=False)
    rng = np.random.default_rng(9)
    obs = rng.uniform(-0.9, 0.9, (1000, 2)).astype(np.float32)
    act = rng.uniform(-0.9, 0.9, (1000, 2)).astype(np.float32)
    true = cost_bandit(obs, act)
    with torch.no_grad():
        sa = torch.cat([torch.as_tensor(obs), torch.as_tensor(act)], 1)
        for critic in (agent.critic1, agent.critic2):
            q, c = agent.critic_values(critic(sa))
            c = c.numpy()
            assert c.shape == (1000, 3) and np.all(c >= 0)
            np.testing.assert_allclose(q[:, 0].numpy(), -np.log(c.sum(1) + 0.01), rtol=1e-5)
            for i, scale in enumerate((0.7, 0.1, 0.008)):  # each within 5 % of its own range
                err = np.abs(c[:, i] - true[:, i]).mean()
                assert err < 0.05 * scale, (i, err)
    q1, q2 = agent.q_values(obs, act)
    target = -np.log(true.sum(1) + 0.01)
    assert np.abs(q1 - target).mean() < 0.02 and np.abs(q2 - target).mean() < 0.02
    # the small cost's action dependence is resolved under the big cost's state variance
    a_opt = np.stack([0.5 * obs[:, 1], -np.ones(1000)], 1).astype(np.float32)
    q_opt = np.minimum(*agent.q_values(obs, np.clip(a_opt, -0.9, 0.9)))
    assert np.mean(q_opt > np.minimum(q1, q2)) > 0.9


def test_cost_heads_need_costs_in_the_batch():
    agent = SAC(OBS, ACT, SACConfig(seed=0, critic_heads="costs"))
    with pytest.raises(ValueError, match="costs"):
        agent.update(random_buffer(300).sample(64, agent.generator))
    with pytest.raises(ValueError, match="n_costs"):
        ReplayBuffer(10, 2, 2, n_costs=3).add_batch(
            np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2), np.zeros((2, 2)), np.ones(2))
    with pytest.raises(ValueError, match="n_costs"):
        ReplayBuffer(10, 2, 2).add_batch(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2),
                                         np.zeros((2, 2)), np.ones(2), np.zeros((2, 3)))


@pytest.mark.parametrize("heads,layernorm", [("costs", False), ("costs", True),
                                             ("total", True)])
def test_cost_heads_and_layernorm_checkpoint_round_trip_is_exact(heads, layernorm):
    cfg = dict(critic_heads=heads, n_costs=3, critic_layernorm=layernorm)
    buf = cost_buffer(2000, 1)
    if heads == "total":  # the same transitions without their costs
        f, buf = buf.fields, ReplayBuffer(2000, 2, 2)
        buf.add_batch(f.obs, f.act, f.rew, f.next_obs, f.done)
    agent = SAC(2, 2, SACConfig(seed=7, **cfg))
    train(agent, buf, 20)
    blob = io.BytesIO()
    torch.save({"agent": agent.state_dict(), "buffer": buf.state_dict()}, blob)
    blob.seek(0)
    saved = torch.load(blob, weights_only=False)
    restored = SAC(2, 2, SACConfig(seed=123, **cfg))
    restored.load_state_dict(saved["agent"])
    buf2 = ReplayBuffer(buf.capacity, 2, 2, n_costs=buf.n_costs)
    buf2.load_state_dict(saved["buffer"])
    assert torch.equal(buf2.data, buf.data)  # a copy: no arithmetic
    # exact: the same computation repeated in one process (test_checkpoint_round_trip_is_exact)
    for a, b in zip(train(agent, buf, 10), train(restored, buf2, 10), strict=True):
        np.testing.assert_equal(a, b)  # exact, NaN (no actor step yet) equal to NaN
    np.testing.assert_equal(train(SAC.from_state_dict(agent.state_dict()), buf, 1),
                            train(agent, buf, 1))


def test_buffer_saved_without_costs_loads_as_before_and_refuses_a_cost_buffer():
    buf = ReplayBuffer(50, 2, 2)
    buf.add_batch(np.ones((5, 2)), np.ones((5, 2)), np.arange(5.0), np.ones((5, 2)), np.ones(5))
    old = buf.state_dict()
    del old["n_costs"]  # as written before cost heads existed
    same = ReplayBuffer(50, 2, 2)
    same.load_state_dict(old)
    assert torch.equal(same.data, buf.data)
    with pytest.raises(ValueError, match="n_costs mismatch: 0 \\(saved\\) != 5"):
        ReplayBuffer(50, 2, 2, n_costs=5).load_state_dict(old)


def test_critic_layernorm_matches_torch_layer_norm():
    agent = SAC(3, 2, SACConfig(seed=4, critic_layernorm=True, critic1_hidden=(16, 8),
                                critic_activation="relu"))
    net = agent.critic1.net
    x = torch.randn(5, 5)
    h = x
    for i, (w, b) in enumerate(net._layers[:-1]):
        ln = torch.nn.LayerNorm(w.shape[1])
        with torch.no_grad():
            ln.weight.copy_(net.norm_gains[i])
            ln.bias.copy_(net.norm_biases[i])
        h = torch.relu(ln(h @ w + b))
    w, b = net._layers[-1]
    torch.testing.assert_close(net(x), h @ w + b)
    assert len(agent.actor.net.norm_gains) == 0  # the actor has none


@pytest.mark.parametrize("layernorm", [False, True])
def test_critic_silu_matches_the_formula_and_has_a_smooth_action_gradient(layernorm):
    agent = SAC(3, 2, SACConfig(seed=4, critic_layernorm=layernorm, critic_activation="silu",
                                critic1_hidden=(16, 8)))
    net = agent.critic1.net
    x = torch.randn(5, 5)
    h = x
    for i, (w, b) in enumerate(net._layers[:-1]):
        h = h @ w + b
        if layernorm:
            h = torch.nn.functional.layer_norm(h, (w.shape[1],), net.norm_gains[i],
                                               net.norm_biases[i])
        h = h * torch.sigmoid(h)
    w, b = net._layers[-1]
    torch.testing.assert_close(net(x), h @ w + b)
    # without layer norm the action gradient of a ReLU critic is piecewise constant, of a
    # SiLU one it is not: tiny steps along one action change it everywhere
    for act, changes in (("relu", False), ("silu", True)):
        a = SAC(3, 2, SACConfig(seed=4, critic_activation=act, critic_layernorm=False))
        sa = torch.randn(64, 5, generator=torch.Generator().manual_seed(1))
        grads = []
        for eps in (0.0, 1e-4):
            z = sa.clone()
            z[:, 3] += eps
            z.requires_grad_(True)
            (g,) = torch.autograd.grad(a.critic1(z).sum(), z)
            grads.append(g[:, 3:])
        moved = (grads[0] - grads[1]).abs().amax(dim=1) > 1e-7
        assert bool(moved.all()) if changes else float(moved.float().mean()) < 0.2
    restored = SAC.from_state_dict(agent.state_dict())
    assert restored.config.critic_activation == "silu"
    torch.testing.assert_close(restored.critic1.net(x), net(x))


@pytest.mark.parametrize("field,value", [("critic_heads", "each"), ("n_costs", 0),
                                         ("cost_eps", 0.0), ("critic_cost_eps", -1.0),
                                         ("critic_cost_weight", float("nan"))])
def test_bad_cost_head_config_raises_naming_field(field, value):
    with pytest.raises(ValueError, match=field):
        SACConfig(**{field: value})


def test_self_imitation_loss_is_the_clipped_advantage_times_the_distance():
    """sil_weight: E[(y - Qbar(s, mu(s)))+ |mu(s) - a|^2], checked against numpy; only the
    actions whose target beats the critics' mean at mu(s) pull (test below: towards them)."""
    agent = SAC(OBS, ACT, SACConfig(seed=3, sil_weight=5.0))
    rng = np.random.default_rng(4)
    obs = torch.as_tensor(rng.uniform(-1, 1, (64, OBS)), dtype=torch.float32)
    act = torch.as_tensor(rng.uniform(-1, 1, (64, ACT)), dtype=torch.float32)
    with torch.no_grad():
        mu = agent.actor.deterministic(obs).numpy()
    q_mu = np.mean(agent.q_values(obs.numpy(), mu), axis=0)
    y = torch.as_tensor(q_mu + rng.normal(0, 0.1, 64), dtype=torch.float32).reshape(-1, 1)
    adv = np.maximum(y.numpy()[:, 0] - q_mu, 0.0)
    assert 0 < np.count_nonzero(adv) < 64
    want = np.mean(adv * ((mu - act.numpy()) ** 2).sum(1))
    loss = agent._self_imitation(obs, act, y)
    np.testing.assert_allclose(loss.item(), want, rtol=1e-5)  # float32 sums against float64
    # no replayed action beat the policy: no pull at all, not even a gradient
    worse = torch.as_tensor(q_mu - 0.01, dtype=torch.float32).reshape(-1, 1)
    agent.actor_flat.grad.zero_()
    agent._self_imitation(obs, act, worse).backward()
    assert agent.actor_flat.grad.abs().max().item() == 0.0
    assert all(p.grad is None or p.grad.abs().max().item() == 0.0
               for p in agent.critic_params)  # the advantage's critics pass no gradient


def test_self_imitation_pulls_the_actor_to_rewarded_actions_its_critic_has_not_learned():
    """With the critics frozen at their random start (they cannot tell good actions from bad),
    self-imitation alone moves the actor's action to the one the buffer says paid off."""
    rng = np.random.default_rng(5)
    n, good = 4000, np.array([0.6, -0.4])
    obs = rng.uniform(-1, 1, (n, 2))
    act = rng.uniform(-1, 1, (n, 2))
    act[: n // 4] = good
    rew = np.where(np.arange(n) < n // 4, 5.0, -5.0)  # far above / below any random critic
    buf = ReplayBuffer(n, 2, 2)
    buf.add_batch(obs, act, rew, obs, np.ones(n))
    dist = {}
    for w in (0.0, 1.0):
        agent = SAC(2, 2, SACConfig(seed=1, sil_weight=w, actor_delay=1, critic_lr=1e-12))
        for _ in range(400):
            agent.update(buf.sample(128, agent.generator), return_info=False)
        a = agent.act(rng.uniform(-1, 1, (200, 2)), deterministic=True)
        dist[w] = float(np.mean(np.linalg.norm(a - good, axis=1)))
    assert dist[1.0] < 0.1 < dist[0.0], dist


def test_self_imitation_refuses_bootstrapped_targets_and_bad_weights():
    with pytest.raises(ValueError, match="sil_weight"):
        SACConfig(sil_weight=1.0, gamma=0.9)
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="sil_weight"):
            SACConfig(sil_weight=bad)
