"""Twin-Q Soft Actor-Critic (Haarnoja et al. 2018, arXiv:1812.05905), as used in the paper.

Section III-B / IV of the paper: a pi-network (3 hidden layers of 32 ReLU units) proposes
the action; two Q-networks (128-64-32 and 128-128-16 ReLU units) estimate the reward of a
state-action pair, and the policy is improved against the lower of the two estimates
(clipped double-Q), which counters the positive bias of a single critic.

One saccade is one episode: the agent sees the state (eq. 1), emits one action (the
pulse-step parameters, eq. 6), and receives one reward (eq. 7). With a one-step episode the
soft Bellman target is just the immediate reward, so the default is ``gamma = 0``: the
critics regress R(s, a), nothing is bootstrapped, and target networks would only add work
(their sole role is to stabilise a bootstrapped target). ``gamma > 0`` with Polyak-averaged
target critics is kept for a multi-step setting (e.g. chained saccades as one episode).

This module knows nothing about the eye. It works on float tensors of ``obs_dim`` /
``act_dim``; actions live in the box [-1, 1]^act_dim. Mapping actions to the environment's
action space, and scaling observations and rewards, are the caller's job (the training
program), so that the same agent serves any task.

All randomness (weight initialisation, exploration noise, minibatch indices when the caller
passes ``SAC.generator`` to :meth:`ReplayBuffer.sample`) is drawn from one
``torch.Generator`` held by the agent and saved in its checkpoint, so two agents with the
same seed fed the same data produce identical losses, and a checkpoint round trip continues
exactly where it stopped.

The update is written lean for speed at the paper's small network sizes (where per-kernel
overhead and memory traffic weigh as much as the arithmetic): own squashed-Gaussian
log-probability with fused ops, one fused Adam over both critics and one over actor and
temperature together (their gradients are independent), each network's parameters in one
flat buffer, MLPs without nested modules and with in-place ReLU, critic weights frozen
while the actor's loss is taken through them, no target critics at gamma = 0, and float
conversion only when asked. (torch.compile, vmap and bf16 gave nothing at this size.)
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

_LOG2 = math.log(2.0)
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


class NonFiniteLossError(FloatingPointError):
    """A loss became NaN or infinite; raised before any optimiser step of that update."""

    def __init__(self, loss: str, update: int):
        super().__init__(f"non-finite {loss} at update {update}")
        self.loss = loss
        self.update = update


# --------------------------------------------------------------------------- configuration


@dataclass
class SACConfig:
    """Hyper-parameters of the agent (defaults follow the paper where it gives them).

    gamma: discount; 0 for one-step episodes (one saccade), where the critic target is R.
    tau: Polyak rate of the target critics (used only with target networks).
    actor_lr, critic_lr, alpha_lr: Adam learning rates.
    batch_size: minibatch size the caller should sample (kept here so one config is enough).
    init_alpha: initial entropy temperature. Small (0.01): on one-step tasks with rewards of
        order 0.1 a temperature of 0.2 keeps the policy far too noisy, alpha = 0 lets the
        std collapse, and auto-tuning from alpha = 1 needs about |ln(alpha*/alpha0)|/alpha_lr
        updates just to get there.
    autotune: tune alpha towards ``target_entropy`` (else alpha stays ``init_alpha``).
    target_entropy: nats; None means -act_dim (the usual heuristic).
    actor_hidden, critic1_hidden, critic2_hidden: hidden layer widths (paper's by default).
    log_std_min, log_std_max: clamp of the Gaussian's log standard deviation.
    use_target_networks: None means "only when gamma > 0".
    seed: seed of the agent's torch.Generator.
    device: torch device string.
    """

    gamma: float = 0.0
    tau: float = 0.005
    actor_lr: float = 3e-4
    critic_lr: float = 1e-3
    alpha_lr: float = 1e-3
    batch_size: int = 256
    init_alpha: float = 0.01
    autotune: bool = True
    target_entropy: float | None = None
    actor_hidden: tuple[int, ...] = (32, 32, 32)
    critic1_hidden: tuple[int, ...] = (128, 64, 32)
    critic2_hidden: tuple[int, ...] = (128, 128, 16)
    log_std_min: float = -5.0
    log_std_max: float = 2.0
    use_target_networks: bool | None = None
    seed: int = 0
    device: str = "cpu"

    def __post_init__(self):
        def fail(name: str, why: str):
            raise ValueError(f"SACConfig.{name} {why} (got {getattr(self, name)!r})")

        if not 0.0 <= self.gamma < 1.0:
            fail("gamma", "must be in [0, 1)")
        if not 0.0 < self.tau <= 1.0:
            fail("tau", "must be in (0, 1]")
        for name in ("actor_lr", "critic_lr", "alpha_lr"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                fail(name, "must be a positive finite learning rate")
        if isinstance(self.batch_size, bool) or int(self.batch_size) != self.batch_size \
                or self.batch_size < 1:
            fail("batch_size", "must be a positive integer")
        self.batch_size = int(self.batch_size)
        if not math.isfinite(self.init_alpha) or self.init_alpha < 0 \
                or (self.autotune and self.init_alpha == 0):
            fail("init_alpha", "must be finite, > 0 when autotuned and >= 0 when fixed")
        if self.target_entropy is not None and not math.isfinite(self.target_entropy):
            fail("target_entropy", "must be finite or None")
        for name in ("actor_hidden", "critic1_hidden", "critic2_hidden"):
            sizes = getattr(self, name)
            if isinstance(sizes, (int, str)) or len(sizes) == 0 \
                    or any(int(h) != h or h < 1 for h in sizes):
                fail(name, "must be a non-empty sequence of positive integers")
            setattr(self, name, tuple(int(h) for h in sizes))  # Hydra hands lists
        if not self.log_std_min < self.log_std_max:
            fail("log_std_min", "must be below log_std_max")
        if self.use_target_networks is None:
            self.use_target_networks = self.gamma > 0


# --------------------------------------------------------------------------- networks


class MLP(nn.Module):
    """Fully connected ReLU net sizes[0] -> ... -> sizes[-1] (no activation on the output).

    Weights and biases ~ U(-1/sqrt(fan_in), 1/sqrt(fan_in)) (PyTorch's Linear default),
    drawn from ``generator`` so that initialisation never touches the global RNG. The
    forward pass calls F.linear / relu_ directly: at these sizes the per-call overhead of
    nested modules and a second activation buffer per layer are a measurable share.
    """

    def __init__(self, sizes: Sequence[int], generator: torch.Generator):
        super().__init__()
        self.layers = nn.ModuleList()
        for n_in, n_out in zip(sizes[:-1], sizes[1:], strict=True):
            linear = nn.utils.skip_init(nn.Linear, n_in, n_out)  # no global-RNG init
            bound = 1.0 / math.sqrt(n_in)
            with torch.no_grad():
                linear.weight.uniform_(-bound, bound, generator=generator)
                linear.bias.uniform_(-bound, bound, generator=generator)
            self.layers.append(linear)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        *hidden, out = self.layers
        for layer in hidden:
            x = F.linear(x, layer.weight, layer.bias).relu_()  # in place: linear keeps no output
        return F.linear(x, out.weight, out.bias)


@contextmanager
def _frozen(params: Sequence[nn.Parameter]):
    """Temporarily stop recording gradients for ``params`` (they still pass gradients on)."""
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


def flatten_parameters_(params: Sequence[nn.Parameter]) -> torch.Tensor:
    """Re-seat ``params`` and their grads as views of one flat tensor, which is returned.

    An Adam over the flat tensor then runs one fused kernel over one buffer instead of one
    per weight matrix, and zeroing the gradients is one fill. Backward accumulates in place
    into the grad views, so the flat grad must be zeroed in place, never set to None;
    ``load_state_dict`` of the modules copies in place too, so the views survive it.
    """
    flat = torch.cat([p.detach().reshape(-1) for p in params])
    flat.grad = torch.zeros_like(flat)
    offset = 0
    for p in params:
        n = p.numel()
        p.data = flat[offset:offset + n].view_as(p)
        p.grad = flat.grad[offset:offset + n].view_as(p)
        offset += n
    return flat


def squashed_gaussian_log_prob(
    x: torch.Tensor, eps: torch.Tensor, log_std: torch.Tensor
) -> torch.Tensor:
    """log pi(a) of a = tanh(x), x = mean + std * eps, eps ~ N(0, I); shape (..., 1).

    Change of variables (SAC paper, appendix C):
    log pi(a) = sum_i [log N(x_i; mean_i, std_i) - log(1 - tanh(x_i)^2)], with
    log N = -eps^2/2 - log std - log(2 pi)/2 and the stable identity
    log(1 - tanh(x)^2) = 2 (log 2 - x - softplus(-2x)).
    """
    # Per dimension that is 2 [x + softplus(-2x) - log_std / 2 - eps^2 / 4] - 2 log 2
    # - log(2 pi) / 2, written with fused ops (fewer kernels, fewer autograd nodes).
    half = torch.addcmul(torch.sub(x + F.softplus(-2.0 * x), log_std, alpha=0.5), eps, eps,
                         value=-0.25)
    const = (2.0 * _LOG2 + _HALF_LOG_2PI) * x.shape[-1]
    return half.sum(-1, keepdim=True).mul(2.0).sub(const)


class Actor(nn.Module):
    """pi-network: tanh-squashed diagonal Gaussian policy on [-1, 1]^act_dim."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (32, 32, 32),
        log_std_min: float = -5.0,
        log_std_max: float = 2.0,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.act_dim = act_dim
        self.log_std_min, self.log_std_max = log_std_min, log_std_max
        # One output layer for mean and log_std together: one matmul instead of two.
        self.net = MLP([obs_dim, *hidden, 2 * act_dim], generator)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and clamped log standard deviation of the pre-squash Gaussian."""
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        return mean, log_std.clamp(self.log_std_min, self.log_std_max)

    def sample(
        self, obs: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised sample a = tanh(mean + std * eps) in [-1, 1] and its log pi(a)."""
        mean, log_std = self(obs)
        eps = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
        x = torch.addcmul(mean, log_std.exp(), eps)  # mean + std * eps
        return torch.tanh(x), squashed_gaussian_log_prob(x, eps, log_std)

    def deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        """tanh of the Gaussian's mean: the noise-free action (used for evaluation)."""
        return torch.tanh(self(obs)[0])


class Critic(nn.Module):
    """Q-network: Q(s, a) as a ReLU MLP on the concatenation [s, a]; output shape (..., 1)."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (128, 64, 32),
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.net = MLP([obs_dim + act_dim, *hidden, 1], generator)

    def forward(self, obs_act: torch.Tensor) -> torch.Tensor:
        """Q of the already concatenated [s, a] (the caller concatenates once for both)."""
        return self.net(obs_act)


# --------------------------------------------------------------------------- replay buffer


class Batch(NamedTuple):
    """A minibatch of transitions; rew and done have shape (B, 1)."""

    obs: torch.Tensor
    act: torch.Tensor
    rew: torch.Tensor
    next_obs: torch.Tensor
    done: torch.Tensor


class ReplayBuffer:
    """Ring buffer of transitions in one preallocated tensor, sampled with one gather.

    Each row is [obs, act, rew, next_obs, done]; the named fields are column views of it,
    so a minibatch is a single index_select followed by free slicing.
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, device: str = "cpu"):
        if int(capacity) != capacity or capacity < 1:
            raise ValueError(f"ReplayBuffer capacity must be a positive integer (got {capacity})")
        self.capacity, self.obs_dim, self.act_dim = int(capacity), obs_dim, act_dim
        self.device = torch.device(device)
        edges = np.cumsum([0, obs_dim, act_dim, 1, obs_dim, 1])
        self._cols = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        self.data = torch.zeros(self.capacity, int(edges[-1]), device=self.device)
        self.pos = 0  # next row to write
        self.size = 0  # rows filled

    def __len__(self) -> int:
        return self.size

    def _fields(self, rows: torch.Tensor) -> Batch:
        return Batch(*(rows[:, c] for c in self._cols))

    @property
    def fields(self) -> Batch:
        """Views of the filled part of the storage (obs, act, rew, next_obs, done)."""
        return self._fields(self.data[: self.size])

    def add_batch(self, obs, act, rew, next_obs, done) -> None:
        """Append n transitions at once (numpy arrays or tensors; rew/done of shape (n,))."""
        parts = [obs, act, rew, next_obs, done]
        parts = [torch.as_tensor(p, dtype=self.data.dtype, device=self.device) for p in parts]
        n = parts[0].shape[0]
        widths = [c.stop - c.start for c in self._cols]
        parts = [p.reshape(n, w) for p, w in zip(parts, widths, strict=True)]
        rows = torch.cat(parts, dim=1)[-self.capacity:]  # older rows would be overwritten
        k = rows.shape[0]
        idx = (self.pos + torch.arange(k, device=self.device)) % self.capacity
        self.data.index_copy_(0, idx, rows)
        self.pos = (self.pos + k) % self.capacity
        self.size = min(self.size + k, self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> Batch:
        """Uniform minibatch (with replacement) drawn with ``generator``."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty ReplayBuffer")
        idx = torch.randint(self.size, (batch_size,), generator=generator, device=self.device)
        return self._fields(self.data.index_select(0, idx))

    def state_dict(self) -> dict[str, Any]:
        return {"data": self.data[: self.size].clone(), "pos": self.pos, "size": self.size,
                "capacity": self.capacity, "obs_dim": self.obs_dim, "act_dim": self.act_dim}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for key in ("capacity", "obs_dim", "act_dim"):
            if state[key] != getattr(self, key):
                raise ValueError(f"ReplayBuffer {key} mismatch: {state[key]} != "
                                 f"{getattr(self, key)}")
        self.data.zero_()
        self.data[: state["size"]] = state["data"].to(self.device)
        self.pos, self.size = int(state["pos"]), int(state["size"])


# --------------------------------------------------------------------------- agent


class SAC:
    """Twin-Q SAC agent: actor, two critics (+ optional targets), entropy temperature.

    Networks are built directly on ``config.device`` and their parameters then live in one
    flat buffer per network (see :func:`flatten_parameters_`): do not move them with
    ``.to()`` afterwards; make a new agent and load a state dict instead.
    """

    def __init__(self, obs_dim: int, act_dim: int, config: SACConfig | None = None):
        cfg = config if config is not None else SACConfig()
        self.config, self.obs_dim, self.act_dim = cfg, obs_dim, act_dim
        self.device = torch.device(cfg.device)
        self.generator = torch.Generator(device=self.device).manual_seed(cfg.seed)
        init_gen = torch.Generator().manual_seed(cfg.seed)  # CPU; nets are built on CPU

        self.actor = Actor(obs_dim, act_dim, cfg.actor_hidden, cfg.log_std_min,
                           cfg.log_std_max, init_gen).to(self.device)
        self.critic1 = Critic(obs_dim, act_dim, cfg.critic1_hidden, init_gen).to(self.device)
        self.critic2 = Critic(obs_dim, act_dim, cfg.critic2_hidden, init_gen).to(self.device)
        self.critic_params = [*self.critic1.parameters(), *self.critic2.parameters()]
        self.actor_params = list(self.actor.parameters())

        self.targets: tuple[Critic, Critic] | None = None
        if cfg.use_target_networks:
            self.targets = (copy.deepcopy(self.critic1), copy.deepcopy(self.critic2))
            for p in (*self.targets[0].parameters(), *self.targets[1].parameters()):
                p.requires_grad_(False)

        self.target_entropy = (-float(act_dim) if cfg.target_entropy is None
                               else float(cfg.target_entropy))
        log_alpha0 = math.log(cfg.init_alpha) if cfg.init_alpha > 0 else -math.inf
        self.log_alpha = torch.tensor(log_alpha0, device=self.device,
                                      requires_grad=cfg.autotune)

        fused = self.device.type in ("cpu", "cuda")
        # One Adam over both critics (their losses are summed and share nothing), on one
        # flat buffer; likewise the actor.
        self.critic_flat = flatten_parameters_(self.critic_params)
        self.actor_flat = flatten_parameters_(self.actor_params)
        self.critic_opt = torch.optim.Adam([self.critic_flat], lr=cfg.critic_lr, fused=fused)
        # Actor and temperature in one Adam (two groups): the actor loss uses alpha detached
        # and the alpha loss uses log pi detached, so their gradients are independent.
        groups = [{"params": [self.actor_flat], "lr": cfg.actor_lr}]
        if cfg.autotune:
            groups.append({"params": [self.log_alpha], "lr": cfg.alpha_lr})
        self.actor_opt = torch.optim.Adam(groups, fused=fused)
        self.n_updates = 0

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    # ------------------------------------------------------------------ acting

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Action(s) in [-1, 1]^act_dim for obs of shape (obs_dim,) or (n, obs_dim)."""
        o = torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=self.device)
        single = o.ndim == 1
        o = o.reshape(1, -1) if single else o
        a = (self.actor.deterministic(o) if deterministic
             else self.actor.sample(o, self.generator)[0])
        a = a.cpu().numpy()
        return a[0] if single else a

    # ------------------------------------------------------------------ learning

    def _check(self, loss: torch.Tensor, name: str) -> None:
        if not math.isfinite(loss.item()):  # the one sync the guard needs
            raise NonFiniteLossError(name, self.n_updates)

    def update(self, batch: Batch | Sequence[torch.Tensor], return_info: bool = True
               ) -> dict[str, float] | None:
        """One gradient step of critics, actor and temperature; floats only if return_info.

        Critics: minimise sum_k E[(Q_k(s, a) - y)^2], y = r (gamma = 0) or
        y = r + gamma (1 - d) [min_k Q'_k(s', a') - alpha log pi(a'|s')], a' ~ pi(s').
        Actor: minimise E[alpha log pi(a|s) - min_k Q_k(s, a)], a ~ pi(s) reparameterised.
        Temperature: minimise E[-log alpha (log pi(a|s) + target_entropy)] (log pi reused).
        """
        obs, act, rew, next_obs, done = batch
        alpha = self.log_alpha.detach().exp()
        cfg = self.config

        # --- critics
        if cfg.gamma == 0.0:
            y = rew
        else:
            with torch.no_grad():
                next_a, next_logp = self.actor.sample(next_obs, self.generator)
                q1_t, q2_t = self.targets if self.targets is not None else (self.critic1,
                                                                            self.critic2)
                next_sa = torch.cat([next_obs, next_a], dim=-1)
                soft_v = torch.min(q1_t(next_sa), q2_t(next_sa)) - alpha * next_logp
                y = rew + cfg.gamma * (1.0 - done) * soft_v
        sa = torch.cat([obs, act], dim=-1)
        q1, q2 = self.critic1(sa), self.critic2(sa)
        critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        self._check(critic_loss, "critic_loss")
        self.critic_flat.grad.zero_()  # in place: the parameters' grads are views of it
        critic_loss.backward()
        self.critic_opt.step()

        # --- actor and temperature (against the freshly updated critics)
        a_pi, logp = self.actor.sample(obs, self.generator)
        sa_pi = torch.cat([obs, a_pi], dim=-1)
        with _frozen(self.critic_params):  # the graph then carries no critic weight grads
            q_pi = torch.min(self.critic1(sa_pi), self.critic2(sa_pi))
        actor_loss = (alpha * logp - q_pi).mean()
        self._check(actor_loss, "actor_loss")
        loss = actor_loss
        if cfg.autotune:
            alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
            loss = loss + alpha_loss
        self.actor_flat.grad.zero_()
        self.log_alpha.grad = None
        loss.backward()
        self.actor_opt.step()

        if self.targets is not None:
            with torch.no_grad():
                for critic, target in zip((self.critic1, self.critic2), self.targets,
                                          strict=True):
                    for p, tp in zip(critic.parameters(), target.parameters(), strict=True):
                        tp.lerp_(p, cfg.tau)
        self.n_updates += 1

        if not return_info:
            return None
        alpha_loss_v = alpha_loss.detach() if cfg.autotune else torch.zeros((), device=alpha.device)
        values = torch.stack([critic_loss.detach(), actor_loss.detach(), alpha, alpha_loss_v,
                              -logp.detach().mean(), q1.detach().mean(), q2.detach().mean(),
                              q_pi.detach().mean()]).tolist()  # one device sync
        keys = ("critic_loss", "actor_loss", "alpha", "alpha_loss", "entropy", "q1_mean",
                "q2_mean", "q_pi_mean")
        return dict(zip(keys, values, strict=True))

    # ------------------------------------------------------------------ checkpoint

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (deep copy) of everything needed to continue bit-exactly.

        The replay buffer is saved apart (:meth:`ReplayBuffer.state_dict`). A copy, because
        module and optimiser state dicts alias the live tensors, and Adam's load_state_dict
        would otherwise share its moment buffers between two agents.
        """
        state = {
            "config": asdict(self.config), "obs_dim": self.obs_dim, "act_dim": self.act_dim,
            "actor": self.actor.state_dict(), "critic1": self.critic1.state_dict(),
            "critic2": self.critic2.state_dict(), "log_alpha": self.log_alpha.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "generator": self.generator.get_state(), "n_updates": self.n_updates,
        }
        if self.targets is not None:
            state["target1"] = self.targets[0].state_dict()
            state["target2"] = self.targets[1].state_dict()
        return copy.deepcopy(state)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` (copied, so ``state`` may be loaded again elsewhere)."""
        state = copy.deepcopy(state)
        if (state["obs_dim"], state["act_dim"]) != (self.obs_dim, self.act_dim):
            raise ValueError(f"checkpoint is for obs_dim, act_dim = {state['obs_dim']}, "
                             f"{state['act_dim']}, agent has {self.obs_dim}, {self.act_dim}")
        self.actor.load_state_dict(state["actor"])
        self.critic1.load_state_dict(state["critic1"])
        self.critic2.load_state_dict(state["critic2"])
        if self.targets is not None:
            self.targets[0].load_state_dict(state["target1"])
            self.targets[1].load_state_dict(state["target2"])
        with torch.no_grad():  # in place: the optimiser holds this very tensor
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.generator.set_state(state["generator"])
        self.n_updates = int(state["n_updates"])

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> SAC:
        """Rebuild an agent (same config) from :meth:`state_dict`."""
        agent = cls(state["obs_dim"], state["act_dim"], SACConfig(**state["config"]))
        agent.load_state_dict(state)
        return agent
