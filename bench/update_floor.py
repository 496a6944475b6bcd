"""Where one SAC update's time goes, and whether fewer, larger operators make it cheaper.

At the paper's network sizes an update is many small operators, each costing about as much
to dispatch as to compute (docs/speed.md). This bench measures, on one torch thread, at the
configured batch size (default config, Hydra overrides change it):

1. **operators**: the operator calls of one update (``torch.profiler``, autograd's included)
   and their mean cost;
2. **the two steps**: CPU ms of the critics' step (forward, loss, backward, Adam) and of the
   actor's step (the actor's sample, both critics at its action, backward, Adam), eager;
3. **stacked twin critics**: both critics as one network whose every layer is one
   ``baddbmm`` over a (2, n_in, n_out) weight (:class:`StackedCritics`), against the same two
   critics as two networks. Stacking needs equal widths, so both sides use the first
   critic's widths twice (``agent.critic1_hidden``): the same arithmetic either way, half the
   operators stacked;
4. ``--compile``: the critics' loss through ``torch.compile`` (inductor), forward and
   backward, beside eager (compiling takes 30-60 s here); ``--cpp-wrapper`` sets inductor's
   C++ wrapper, which removes its Python per-kernel call.

Steps are timed in ``--rounds`` interleaved rounds of ``--n`` steps on a fixed random batch;
the least CPU ms of the rounds is printed (the least disturbed by other processes).

    python -m bench.update_floor [--n 300] [--rounds 3] [--compile] [--cpp-wrapper]
        [HYDRA OVERRIDES ...]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import torch
import torch.nn.functional as F
from hydra.errors import HydraException
from torch import nn

from agents.config import ConfigError, build_configs
from agents.sac import SAC, Critic, FlatAdam, _frozen, flatten_parameters_
from bench.train_speed import compose

OBS_DIM, ACT_DIM = 8, 9  # eye3's observation (eq. 1) and action (eq. 6)


class StackedCritics(nn.Module):
    """Two critics of equal widths as one network: layer i is h <- SiLU(LN(h W_i + b_i) g_i
    + c_i) with W_i of shape (2, n_in, n_out), one ``baddbmm`` for both critics; the output
    has shape (2, B, n_out). :meth:`from_critics` copies two :class:`agents.sac.Critic`'s
    weights, so both give the same Q (tests/test_update_floor.py)."""

    def __init__(self, sizes: list[int]):
        super().__init__()
        pairs = list(zip(sizes[:-1], sizes[1:], strict=True))
        self.weights = nn.ParameterList(nn.Parameter(torch.zeros(2, i, o)) for i, o in pairs)
        self.biases = nn.ParameterList(nn.Parameter(torch.zeros(2, 1, o)) for _, o in pairs)
        self.gains = nn.ParameterList(nn.Parameter(torch.ones(2, 1, o)) for o in sizes[1:-1])
        self.shifts = nn.ParameterList(nn.Parameter(torch.zeros(2, 1, o)) for o in sizes[1:-1])

    @classmethod
    def from_critics(cls, c1: Critic, c2: Critic) -> StackedCritics:
        n1, n2 = c1.net, c2.net
        sizes = [n1.weights[0].shape[0]] + [w.shape[1] for w in n1.weights]
        if sizes != [n2.weights[0].shape[0]] + [w.shape[1] for w in n2.weights]:
            raise ValueError("stacked critics need equal widths")
        if not (n1.activation == n2.activation == "silu" and n1._norms and n2._norms):
            raise ValueError("stacked critics are written for layer-normed SiLU critics")
        net = cls(sizes)
        with torch.no_grad():
            for dst, a, b in ((net.weights, n1.weights, n2.weights),
                              (net.biases, n1.biases, n2.biases),
                              (net.gains, n1.norm_gains, n2.norm_gains),
                              (net.shifts, n1.norm_biases, n2.norm_biases)):
                for d, x, y in zip(dst, a, b, strict=True):
                    d.copy_(torch.stack([x, y]).reshape(d.shape))
        return net

    def forward(self, obs_act: torch.Tensor) -> torch.Tensor:
        x = obs_act.expand(2, *obs_act.shape)
        *hidden, last = range(len(self.weights))
        for i in hidden:
            x = torch.baddbmm(self.biases[i], x, self.weights[i])
            x = F.silu(torch.addcmul(self.shifts[i], F.layer_norm(x, (x.shape[-1],)),
                                     self.gains[i]))
        return torch.baddbmm(self.biases[last], x, self.weights[last])


def least_ms(steps: dict, n: int, rounds: int) -> dict[str, float]:
    """The least CPU ms per call of each of ``steps`` over ``rounds`` interleaved rounds."""
    best = {name: float("inf") for name in steps}
    for _ in range(rounds):
        for name, fn in steps.items():
            for _ in range(min(20, n)):
                fn()
            t = time.thread_time()
            for _ in range(n):
                fn()
            best[name] = min(best[name], 1e3 * (time.thread_time() - t) / n)
    return best


def op_calls(agent: SAC, batch, n: int = 50) -> tuple[float, float]:
    """(operator calls, self CPU us) per update, from ``torch.profiler`` over ``n`` updates."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(n):
            agent.update(batch, return_info=False)
    events = prof.key_averages()
    return (sum(e.count for e in events) / n,
            sum(e.self_cpu_time_total for e in events) / n)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300, help="steps per round")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds")
    ap.add_argument("--compile", action="store_true", help="also time torch.compile's loss")
    ap.add_argument("--cpp-wrapper", action="store_true", help="inductor's C++ wrapper")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides (the agent's keys)")
    args = ap.parse_args(argv)
    if args.n < 1 or args.rounds < 1:
        ap.error("--n and --rounds must be >= 1")
    try:
        _, sac_cfg, _ = build_configs(compose(args.overrides))
    except (HydraException, ConfigError) as exc:
        ap.error(str(exc).splitlines()[0])
    if sac_cfg.device != "cpu":
        ap.error("bench.update_floor times the update on the CPU (agent.device=cpu); a GPU's "
                 "updates are timed by bench.train_speed --variant agent.device=cuda")
    torch.set_num_threads(1)
    gen = torch.Generator().manual_seed(0)
    b = sac_cfg.batch_size
    obs, act = torch.randn(b, OBS_DIM, generator=gen), torch.rand(b, ACT_DIM, generator=gen)
    rew = -torch.rand(b, 1, generator=gen)
    batch = (obs, act * 2 - 1, rew, obs, torch.ones(b, 1))

    agent = SAC(OBS_DIM, ACT_DIM, sac_cfg)
    n_ops, self_us = op_calls(agent, batch)
    print(f"one update (batch {b}, actor_delay {sac_cfg.actor_delay}): {n_ops:.0f} operator "
          f"calls, {self_us / n_ops:.1f} us of self CPU each under the profiler")

    critic_only = SAC(OBS_DIM, ACT_DIM, replace(sac_cfg, actor_delay=10**9))
    alpha = agent.alpha
    steps = {"critic step (the config's critics)": lambda: critic_only.update(batch, False),
             "actor step (the config's critics)": lambda: agent._actor_step(obs, alpha)}

    equal = replace(sac_cfg, actor_delay=10**9, critic2_hidden=sac_cfg.critic1_hidden)
    pair = SAC(OBS_DIM, ACT_DIM, equal)
    stacked = StackedCritics.from_critics(pair.critic1, pair.critic2)
    s_params = list(stacked.parameters())
    s_flat = flatten_parameters_(s_params)
    s_opt = FlatAdam(s_flat, sac_cfg.critic_lr)

    def stacked_critic():
        q = stacked(torch.cat([batch[0], batch[1]], dim=-1))
        loss = (q - rew).square().mean(dim=(1, 2)).sum()
        s_flat.grad.zero_()
        loss.backward()
        s_opt.step()

    def stacked_actor():
        a_pi, logp = pair.actor.sample(obs, pair.generator)
        with _frozen(s_params):
            q = stacked(torch.cat([obs, a_pi], dim=-1))
            q_pi = torch.min(q[0], q[1])
        loss = (alpha * logp - q_pi).mean()
        pair.actor_flat.grad.zero_()
        loss.backward()
        pair.actor_opt.step()

    w = "-".join(str(h) for h in sac_cfg.critic1_hidden)
    steps |= {f"critic step, two {w} critics": lambda: pair.update(batch, False),
              f"actor step, two {w} critics": lambda: pair._actor_step(obs, alpha),
              f"critic step, two {w} stacked": stacked_critic,
              f"actor step, two {w} stacked": stacked_actor}

    if args.compile:
        import torch._inductor.config as inductor

        inductor.cpp_wrapper = args.cpp_wrapper
        c1, c2 = critic_only.critic1, critic_only.critic2

        def loss_fn(o, a, y):
            sa = torch.cat([o, a], dim=-1)
            return F.mse_loss(c1(sa), y) + F.mse_loss(c2(sa), y)

        compiled = torch.compile(loss_fn, dynamic=False)

        def compiled_critic():
            loss = compiled(batch[0], batch[1], rew)
            critic_only.critic_flat.grad.zero_()
            loss.backward()
            critic_only.critic_opt.step()

        t0 = time.perf_counter()
        compiled_critic()
        print(f"torch.compile (cpp_wrapper {args.cpp_wrapper}): {time.perf_counter() - t0:.1f} s "
              f"to compile")
        steps["critic step, compiled loss (the config's critics)"] = compiled_critic

    best = least_ms(steps, args.n, args.rounds)
    base = best["critic step (the config's critics)"]
    print(f"CPU ms per step, least of {args.rounds} rounds of {args.n} (one torch thread):")
    for name, ms in best.items():
        print(f"  {name:52s} {ms:6.3f}  x{ms / base:.2f} of the config's critic step")


if __name__ == "__main__":
    main()
