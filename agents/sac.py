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

All randomness is the agent's own: weights are initialised from a generator seeded with
``config.seed``, and exploration noise (and minibatch indices, when the caller passes
``SAC.generator`` to :meth:`ReplayBuffer.sample`) come from one ``torch.Generator`` held by
the agent and saved in its checkpoint. Two agents with the same seed fed the same data
produce identical losses, and a checkpoint round trip continues exactly where it stopped.

The update is written lean for speed at the paper's small network sizes (where per-kernel
overhead and memory traffic weigh as much as the arithmetic): own squashed-Gaussian
log-probability with fused ops; each network's parameters in one flat buffer, with one
in-place Adam over both critics and one over the actor; the temperature a Python float
with its own scalar Adam fed by the actor step's log pi (no extra actor pass, no tensor);
MLPs without nested modules or transposes, with in-place ReLU; critic weights frozen while
the actor's loss is taken through them; no target critics at gamma = 0; floats only when
asked. (torch.compile, vmap, bf16 and a hand-written backward gave nothing at this size:
the update is bound by its kernels, docs/speed.md; ``actor_delay`` is the schedule's lever.)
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

ACTIVATIONS = ("relu", "silu")  # SACConfig.critic_activation

_LOG2 = math.log(2.0)
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


class NonFiniteLossError(FloatingPointError):
    """A loss became NaN or infinite in :meth:`SAC.update`; that update is not completed.

    ``stepped`` names the optimisers that had already stepped in it: none for ``critic_loss``
    (checked before any step), ``("critic",)`` for ``actor_loss``: that loss is taken against
    the freshly stepped critics, so it cannot be checked earlier without another forward pass.
    The actor's weights, the temperature, the target critics and ``n_updates`` are unchanged.
    """

    def __init__(self, loss: str, update: int, stepped: tuple[str, ...] = ()):
        done = f" (already stepped: {', '.join(stepped)})" if stepped else ""
        super().__init__(f"non-finite {loss} at update {update}{done}")
        self.loss = loss
        self.update = update
        self.stepped = tuple(stepped)


# --------------------------------------------------------------------------- configuration


@dataclass
class SACConfig:
    """Hyper-parameters of the agent.

    Network sizes are the paper's; it gives no other value, so the learning rates and tau
    are the usual SAC ones, and gamma and init_alpha are chosen for one-step episodes.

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
    target_entropy_final: nats; when set, :meth:`set_progress` moves the target linearly
        from ``target_entropy`` (start of training) to this (end): an entropy schedule,
        broad exploration first, a precise policy last. None: a fixed target.
    target_entropy_end: fraction of training in (0, 1] at which the schedule reaches
        ``target_entropy_final``; the target stays there for the rest (1: at the end).
    actor_hidden, critic1_hidden, critic2_hidden: hidden layer widths (paper's by default).
    log_std_min, log_std_max: clamp of the Gaussian's log standard deviation.
    use_target_networks: None means "only when gamma > 0".
    actor_q: what the actor ascends: "min" of the twin critics (clipped double-Q, the
        paper's) or their "mean". With gamma = 0 nothing is bootstrapped, so the min's
        pessimism corrects no bias; it only keeps the actor out of actions it has not tried.
    critic_heads: what each critic predicts. "total": the critic target y itself (one
        output). "costs": ``n_costs`` non-negative outputs (softplus), one per weighted cost
        of the reward (the caller stores them in the replay buffer), and
        Q = -log(sum of the predicted costs + cost_eps), the transform of the critic target
        (the training program sets ``cost_eps`` to its ``train.reward_eps``). Trained on
        (Q - y)^2 plus ``critic_cost_weight`` times the mean over the costs of
        (log(c_pred + critic_cost_eps) - log(c + critic_cost_eps))^2, which puts the small
        costs on the scale of the large ones: the action-dependent part of one cost is then
        not drowned by the state-dependent variance of another.
    critic_cost_weight, critic_cost_eps, n_costs, cost_eps: see ``critic_heads``.
    critic_layernorm: layer normalisation (with gain and bias) before each hidden
        nonlinearity of the critics.
    critic_activation: the critics' hidden nonlinearity, "relu" (the paper's) or "silu"
        (x sigmoid(x), smooth: the actor ascends the critic's action gradient, which a ReLU
        net makes piecewise constant).
    seed: seed of the agent's torch.Generator.
    device: torch device string ("cpu", "cuda", "cuda:1"): where the networks, the updates
        and the replay buffer live (the simulation stays on the CPU).
    actor_delay: the actor and the temperature step on every ``actor_delay``-th update only
        (TD3's delayed policy update, Fujimoto et al. 2018); the critics step on every one.
        1: every update (SAC's usual schedule). An actor step costs about half an update.
        The default, 2 with ``batch_size`` 128, learns as the former 1 with 256 did (gap to
        the optimum 0.023 against 0.024 over seeds 0-2) in 0.57x the update time
        (docs/speed.md).
    sil_weight: self-imitation (Oh et al. 2018, "Self-Imitation Learning", ICML), 0: off.
        The actor's loss gains ``sil_weight * E[(y - Qbar(s, mu(s)))+ |mu(s) - a|^2]`` over
        the minibatch, mu(s) the actor's noise-free action and Qbar the mean of the twin
        critics there: the actor is pulled to the replayed actions whose observed critic
        target y beat what its critics expect of its own action. Only with ``gamma = 0``
        (then y is the action's own reward, not an estimate). Unlike the critics' action
        gradient it needs no critic that generalises off the policy's actions.
    """

    gamma: float = 0.0
    tau: float = 0.005
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    alpha_lr: float = 1e-3
    batch_size: int = 128  # half the paper-era 256: as good on 3 seeds, 0.57x the update
    init_alpha: float = 0.01
    autotune: bool = True
    target_entropy: float | None = 0.0
    target_entropy_final: float | None = -36.0
    target_entropy_end: float = 1.0
    actor_hidden: tuple[int, ...] = (32, 32, 32)
    critic1_hidden: tuple[int, ...] = (128, 64, 32)
    critic2_hidden: tuple[int, ...] = (128, 128, 16)
    log_std_min: float = -5.0
    log_std_max: float = 2.0
    use_target_networks: bool | None = None
    actor_q: str = "min"
    critic_heads: str = "total"
    critic_cost_weight: float = 1.0
    critic_cost_eps: float = 0.002
    n_costs: int = 5
    cost_eps: float = 0.01
    critic_layernorm: bool = True
    critic_activation: str = "silu"
    seed: int = 0
    device: str = "cpu"
    actor_delay: int = 2  # the actor steps on every other update (docs/speed.md: 3 seeds)
    sil_weight: float = 0.0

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
        for name in ("target_entropy", "target_entropy_final"):
            if getattr(self, name) is not None and not math.isfinite(getattr(self, name)):
                fail(name, "must be finite or None")
        if not (isinstance(self.target_entropy_end, (int, float))
                and not isinstance(self.target_entropy_end, bool)
                and 0.0 < self.target_entropy_end <= 1.0):
            fail("target_entropy_end", "must be a fraction of training in (0, 1]")
        for name in ("actor_hidden", "critic1_hidden", "critic2_hidden"):
            sizes = getattr(self, name)
            if isinstance(sizes, (int, str)) or len(sizes) == 0 \
                    or any(int(h) != h or h < 1 for h in sizes):
                fail(name, "must be a non-empty sequence of positive integers")
            setattr(self, name, tuple(int(h) for h in sizes))  # Hydra hands lists
        if not self.log_std_min < self.log_std_max:
            fail("log_std_min", "must be below log_std_max")
        if self.actor_q not in ("min", "mean"):
            fail("actor_q", "must be 'min' or 'mean'")
        if self.critic_activation not in ACTIVATIONS:
            fail("critic_activation", f"must be one of {sorted(ACTIVATIONS)}")
        if self.critic_heads not in ("total", "costs"):
            fail("critic_heads", "must be 'total' or 'costs'")
        if isinstance(self.n_costs, bool) or int(self.n_costs) != self.n_costs \
                or self.n_costs < 1:
            fail("n_costs", "must be a positive integer")
        self.n_costs = int(self.n_costs)
        for name in ("cost_eps", "critic_cost_eps"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                fail(name, "must be a positive finite number")
        if not (math.isfinite(self.critic_cost_weight) and self.critic_cost_weight >= 0):
            fail("critic_cost_weight", "must be a finite number >= 0")
        if isinstance(self.actor_delay, bool) or int(self.actor_delay) != self.actor_delay \
                or self.actor_delay < 1:
            fail("actor_delay", "must be a positive integer")
        self.actor_delay = int(self.actor_delay)
        if not (math.isfinite(self.sil_weight) and self.sil_weight >= 0):
            fail("sil_weight", "must be a finite number >= 0")
        if self.sil_weight > 0 and self.gamma != 0.0:
            fail("sil_weight", "needs gamma = 0 (the target y is then the action's own reward)")
        try:
            dev = torch.device(self.device)
        except (RuntimeError, TypeError):
            fail("device", "must be a torch device string such as 'cpu' or 'cuda'")
        if dev.type == "cuda" and not torch.cuda.is_available():
            fail("device", "names CUDA, but torch finds no CUDA device here")
        if self.use_target_networks is None:
            self.use_target_networks = self.gamma > 0


# --------------------------------------------------------------------------- networks


class MLP(nn.Module):
    """Fully connected ReLU net sizes[0] -> ... -> sizes[-1]: h <- relu(h W_i + b_i).

    W_i is stored (fan_in, fan_out), so a layer is one addmm with no transpose (nn.Linear
    costs an extra transpose op and autograd node per layer), and the ReLU runs in place
    (addmm keeps no output for its backward). At these sizes each op's dispatch overhead
    is a measurable share of an update. Weights and biases ~ U(-1/sqrt(fan_in),
    1/sqrt(fan_in)) as in nn.Linear, drawn from ``generator`` (never the global RNG).
    """

    def __init__(self, sizes: Sequence[int], generator: torch.Generator,
                 layernorm: bool = False, activation: str = "relu"):
        super().__init__()
        self.activation = activation
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        for n_in, n_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(n_in)
            w = torch.empty(n_in, n_out).uniform_(-bound, bound, generator=generator)
            b = torch.empty(n_out).uniform_(-bound, bound, generator=generator)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))
        # layernorm: h <- relu(LN(h W_i + b_i) * g_i + c_i) on the hidden layers (g = 1, c = 0)
        self.norm_gains, self.norm_biases = nn.ParameterList(), nn.ParameterList()
        if layernorm:
            for n in sizes[1:-1]:
                self.norm_gains.append(nn.Parameter(torch.ones(n)))
                self.norm_biases.append(nn.Parameter(torch.zeros(n)))
        self._set_layers()

    def _set_layers(self) -> None:
        self._layers = list(zip(self.weights, self.biases, strict=True))  # fast to iterate
        self._norms = list(zip(self.norm_gains, self.norm_biases, strict=True))

    def _apply(self, fn, recurse=True):  # .to() / .double() may replace the parameters
        out = super()._apply(fn, recurse)
        self._set_layers()
        return out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        *hidden, (w_out, b_out) = self._layers
        if self.activation == "silu":
            for i, (w, b) in enumerate(hidden):
                x = torch.addmm(b, x, w)
                if self._norms:
                    x = F.layer_norm(x, (w.shape[1],), *self._norms[i])
                x = F.silu(x)
        elif self._norms:
            for (w, b), (g, c) in zip(hidden, self._norms, strict=True):
                x = F.layer_norm(torch.addmm(b, x, w), (w.shape[1],), g, c).relu_()
        else:
            for w, b in hidden:
                x = torch.addmm(b, x, w).relu_()
        return torch.addmm(b_out, x, w_out)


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


def flatten_parameters_(params: Sequence[nn.Parameter], grads: bool = True) -> torch.Tensor:
    """Re-seat ``params`` (and their grads) as views of one flat tensor, which is returned.

    An Adam step over the flat tensor is then a few kernels over one buffer instead of a few
    per weight matrix, zeroing the gradients is one fill, and a Polyak average is one lerp.
    Backward accumulates in place into the grad views, so the flat grad must be zeroed in
    place, never set to None; ``load_state_dict`` of the modules copies in place too, so
    the views survive it.
    """
    flat = torch.cat([p.detach().reshape(-1) for p in params])
    if grads:
        flat.grad = torch.zeros_like(flat)
    offset = 0
    for p in params:
        n = p.numel()
        p.data = flat[offset:offset + n].view_as(p)
        if grads:
            p.grad = flat.grad[offset:offset + n].view_as(p)
        offset += n
    return flat


class FlatAdam:
    """Adam (Kingma & Ba 2015, Algorithm 1) in place on one flat tensor, from its ``.grad``.

    The arithmetic of torch.optim.Adam's single-tensor path, as five in-place kernels with
    no per-step bookkeeping over parameter groups: at the paper's sizes that is ~5 % of an
    update faster than torch's fused Adam on the same flat buffer.
    param -= lr / (1 - b1^t) * m / (sqrt(v / (1 - b2^t)) + eps).
    """

    def __init__(self, param: torch.Tensor, lr: float, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8):
        self.param, self.lr, self.betas, self.eps = param, lr, betas, eps
        self.t = 0
        self.m, self.v = torch.zeros_like(param), torch.zeros_like(param)

    @torch.no_grad()
    def step(self) -> None:
        b1, b2 = self.betas
        g = self.param.grad
        self.t += 1
        self.m.lerp_(g, 1.0 - b1)
        self.v.mul_(b2).addcmul_(g, g, value=1.0 - b2)
        denom = self.v.sqrt().div_(math.sqrt(1.0 - b2 ** self.t)).add_(self.eps)
        self.param.addcdiv_(self.m, denom, value=-self.lr / (1.0 - b1 ** self.t))

    def state_dict(self) -> dict[str, Any]:
        return {"t": self.t, "m": self.m.clone(), "v": self.v.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.t = int(state["t"])
        self.m.copy_(state["m"])
        self.v.copy_(state["v"])


class ScalarAdam:
    """Adam on one Python float (the temperature log alpha): no tensor, no kernel.

    value -= lr * m_hat / (sqrt(v_hat) + eps), as :class:`FlatAdam`.
    """

    def __init__(self, lr: float, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        self.lr, self.betas, self.eps = lr, betas, eps
        self.t, self.m, self.v = 0, 0.0, 0.0

    def step(self, value: float, grad: float) -> float:
        b1, b2 = self.betas
        self.t += 1
        self.m = b1 * self.m + (1.0 - b1) * grad
        self.v = b2 * self.v + (1.0 - b2) * grad * grad
        m_hat, v_hat = self.m / (1.0 - b1 ** self.t), self.v / (1.0 - b2 ** self.t)
        return value - self.lr * m_hat / (math.sqrt(v_hat) + self.eps)

    def state_dict(self) -> dict[str, float]:
        return {"t": self.t, "m": self.m, "v": self.v}

    def load_state_dict(self, state: dict[str, float]) -> None:
        self.t, self.m, self.v = int(state["t"]), float(state["m"]), float(state["v"])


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
    """Q-network: Q(s, a) as a ReLU MLP on the concatenation [s, a]; output shape (..., n_out).

    ``n_out`` is 1 (Q itself) or, with ``SACConfig.critic_heads = "costs"``, the number of
    costs (pre-softplus outputs, see :meth:`SAC.critic_values`).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (128, 64, 32),
        generator: torch.Generator | None = None,
        n_out: int = 1,
        layernorm: bool = False,
        activation: str = "relu",
    ):
        super().__init__()
        generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.net = MLP([obs_dim + act_dim, *hidden, n_out], generator, layernorm, activation)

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


class CostBatch(NamedTuple):
    """A :class:`Batch` with the transitions' weighted costs, shape (B, n_costs), last."""

    obs: torch.Tensor
    act: torch.Tensor
    rew: torch.Tensor
    next_obs: torch.Tensor
    done: torch.Tensor
    costs: torch.Tensor


class ReplayBuffer:
    """Ring buffer of transitions in one preallocated tensor, sampled with one gather.

    Each row is [obs, act, rew, next_obs, done] and, with ``n_costs > 0``, the saccade's
    ``n_costs`` weighted costs (for ``SACConfig.critic_heads = "costs"``); the named fields
    are column views of it, so a minibatch is a single index_select followed by free slicing.
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, device: str = "cpu",
                 n_costs: int = 0):
        if int(capacity) != capacity or capacity < 1:
            raise ValueError(f"ReplayBuffer capacity must be a positive integer (got {capacity})")
        if int(n_costs) != n_costs or n_costs < 0:
            raise ValueError(f"ReplayBuffer n_costs must be an integer >= 0 (got {n_costs})")
        self.capacity, self.obs_dim, self.act_dim = int(capacity), obs_dim, act_dim
        self.n_costs = int(n_costs)
        self.device = torch.device(device)
        widths = [obs_dim, act_dim, 1, obs_dim, 1] + ([self.n_costs] if self.n_costs else [])
        edges = np.cumsum([0, *widths])
        self._cols = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        self.data = torch.zeros(self.capacity, int(edges[-1]), device=self.device)
        self.pos = 0  # next row to write
        self.size = 0  # rows filled

    def __len__(self) -> int:
        return self.size

    def _fields(self, rows: torch.Tensor) -> Batch | CostBatch:
        return (CostBatch if self.n_costs else Batch)(*(rows[:, c] for c in self._cols))

    @property
    def fields(self) -> Batch | CostBatch:
        """Views of the filled part of the storage (obs, act, rew, next_obs, done, costs)."""
        return self._fields(self.data[: self.size])

    def add_batch(self, obs, act, rew, next_obs, done, costs=None) -> None:
        """Append n transitions at once (numpy arrays or tensors; rew/done of shape (n,),
        ``costs`` (n, n_costs): required exactly when the buffer has ``n_costs > 0``)."""
        if (costs is None) != (self.n_costs == 0):
            raise ValueError(f"ReplayBuffer with n_costs = {self.n_costs} "
                             f"{'needs' if self.n_costs else 'takes no'} costs")
        parts = [obs, act, rew, next_obs, done] + ([costs] if self.n_costs else [])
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

    def sample(self, batch_size: int, generator: torch.Generator | None = None
               ) -> Batch | CostBatch:
        """Uniform minibatch (with replacement) drawn with ``generator``."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty ReplayBuffer")
        idx = torch.randint(self.size, (batch_size,), generator=generator, device=self.device)
        return self._fields(self.data.index_select(0, idx))

    def state_dict(self) -> dict[str, Any]:
        return {"data": self.data[: self.size].clone(), "pos": self.pos, "size": self.size,
                "capacity": self.capacity, "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                "n_costs": self.n_costs}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`; a buffer saved before ``n_costs`` existed has none."""
        for key in ("capacity", "obs_dim", "act_dim", "n_costs"):
            saved = state.get(key, 0) if key == "n_costs" else state[key]
            if saved != getattr(self, key):
                raise ValueError(f"ReplayBuffer {key} mismatch: {saved} (saved) != "
                                 f"{getattr(self, key)}")
        if state["data"].shape[1:] != self.data.shape[1:]:
            raise ValueError(f"ReplayBuffer row width mismatch: {tuple(state['data'].shape[1:])}"
                             f" (saved) != {tuple(self.data.shape[1:])}")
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
        n_out = cfg.n_costs if cfg.critic_heads == "costs" else 1
        self.critic1 = Critic(obs_dim, act_dim, cfg.critic1_hidden, init_gen, n_out,
                              cfg.critic_layernorm, cfg.critic_activation).to(self.device)
        self.critic2 = Critic(obs_dim, act_dim, cfg.critic2_hidden, init_gen, n_out,
                              cfg.critic_layernorm, cfg.critic_activation).to(self.device)
        self.critic_params = [*self.critic1.parameters(), *self.critic2.parameters()]
        self.actor_params = list(self.actor.parameters())

        self.targets: tuple[Critic, Critic] | None = None
        if cfg.use_target_networks:
            self.targets = (copy.deepcopy(self.critic1), copy.deepcopy(self.critic2))
            target_params = [*self.targets[0].parameters(), *self.targets[1].parameters()]
            for p in target_params:
                p.requires_grad_(False)
            self.target_flat = flatten_parameters_(target_params, grads=False)

        self.target_entropy_start = (-float(act_dim) if cfg.target_entropy is None
                                     else float(cfg.target_entropy))
        self.target_entropy = self.target_entropy_start
        self.log_alpha = math.log(cfg.init_alpha) if cfg.init_alpha > 0 else -math.inf
        self.alpha_opt = ScalarAdam(cfg.alpha_lr)

        # One Adam over both critics (their losses are summed and share nothing), on one
        # flat buffer; likewise the actor.
        self.critic_flat = flatten_parameters_(self.critic_params)
        self.actor_flat = flatten_parameters_(self.actor_params)
        self.critic_opt = FlatAdam(self.critic_flat, cfg.critic_lr)
        self.actor_opt = FlatAdam(self.actor_flat, cfg.actor_lr)
        self.n_updates = 0
        # (actor loss, Q at pi, log pi) of the last actor step, for the info of an update
        # (its actor step may be delayed, ``actor_delay``); a report only, nothing learns from it
        self._last_actor: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None

    @property
    def alpha(self) -> float:
        return math.exp(self.log_alpha)

    # ------------------------------------------------------------------ acting

    def scale_learning_rates(self, scale: float) -> None:
        """Set every learning rate to ``scale`` times its configured value (a schedule)."""
        cfg = self.config
        self.critic_opt.lr = cfg.critic_lr * scale
        self.actor_opt.lr = cfg.actor_lr * scale
        self.alpha_opt.lr = cfg.alpha_lr * scale

    def set_progress(self, progress: float, lr_final_fraction: float = 1.0) -> None:
        """Schedules at ``progress`` in [0, 1] of training: learning rates fall linearly to
        ``lr_final_fraction`` of their configured values, and the target entropy moves
        linearly to ``target_entropy_final`` (if set), reached at ``target_entropy_end``."""
        p = min(max(float(progress), 0.0), 1.0)
        self.scale_learning_rates(1.0 - (1.0 - lr_final_fraction) * p)
        final = self.config.target_entropy_final
        if final is not None:
            start = self.target_entropy_start
            q = min(p / self.config.target_entropy_end, 1.0)
            self.target_entropy = start + (final - start) * q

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

    def _check(self, loss: torch.Tensor, name: str, stepped: tuple[str, ...] = ()) -> None:
        if not math.isfinite(loss.item()):  # the one sync the guard needs
            raise NonFiniteLossError(name, self.n_updates, stepped)

    def critic_values(self, out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(Q, predicted costs) of a critic's raw output: (out, None) with one head, else
        c = softplus(out) and Q = -log(sum_i c_i + cost_eps) (``critic_heads = "costs"``)."""
        if self.config.critic_heads == "total":
            return out, None
        c = F.softplus(out)
        return torch.log(c.sum(-1, keepdim=True).add_(self.config.cost_eps)).neg_(), c

    def twin_q(self, sa: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(Q1, Q2) of the two critics at the concatenated ``sa`` (..., obs_dim + act_dim)."""
        return (self.critic_values(self.critic1(sa))[0],
                self.critic_values(self.critic2(sa))[0])

    @torch.no_grad()
    def q_values(self, obs, act) -> tuple[np.ndarray, np.ndarray]:
        """The twin critics' Q(s, a), each of shape (n,), for arrays obs (n, obs_dim) and
        act (n, act_dim) (a diagnostic)."""
        o = torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=self.device)
        a = torch.as_tensor(np.asarray(act), dtype=torch.float32, device=self.device)
        sa = torch.cat([o.reshape(-1, self.obs_dim), a.reshape(-1, self.act_dim)], dim=-1)
        return tuple(q[:, 0].cpu().numpy() for q in self.twin_q(sa))

    def q_gradient(self, obs, act) -> np.ndarray:
        """d min(Q1, Q2) / d a at arrays obs (n, obs_dim), act (n, act_dim): the direction the
        actor is pushed along, shape (n, act_dim) (a diagnostic; ``bench.learning`` compares
        it with the reward's own gradient)."""
        o = torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=self.device)
        a = torch.as_tensor(np.asarray(act), dtype=torch.float32, device=self.device)
        a = a.reshape(-1, self.act_dim).clone().requires_grad_(True)
        sa = torch.cat([o.reshape(-1, self.obs_dim), a], dim=-1)
        with _frozen(self.critic_params):
            q = torch.min(*self.twin_q(sa))
            (grad,) = torch.autograd.grad(q.sum(), a)
        return grad.cpu().numpy()

    def update(self, batch: Batch | CostBatch | Sequence[torch.Tensor], return_info: bool = True
               ) -> dict[str, float] | None:
        """One gradient step of critics, actor and temperature; floats only if return_info.

        Critics: minimise sum_k E[(Q_k(s, a) - y)^2], y = r (gamma = 0) or
        y = r + gamma (1 - d) [min_k Q'_k(s', a') - alpha log pi(a'|s')], a' ~ pi(s').
        With ``critic_heads = "costs"`` (the batch's sixth field holds the costs c),
        Q_k = -log(sum_i c_k,i(s, a) + cost_eps), plus ``critic_cost_weight`` times
        sum_k E[mean_i (log(c_k,i + e) - log(c_i + e))^2], e = ``critic_cost_eps``.
        Actor: minimise E[alpha log pi(a|s) - min_k Q_k(s, a)], a ~ pi(s) reparameterised.
        Temperature: minimise E[-log alpha (log pi(a|s) + target_entropy)], whose gradient
        in log alpha is -(E[log pi] + target_entropy), from the actor step's own log pi.
        Actor and temperature step on every ``actor_delay``-th update only (default: each).
        With ``sil_weight`` > 0 the actor's loss adds sil_weight E[(y - Qbar(s, mu(s)))+
        |mu(s) - a|^2] (self-imitation, see SACConfig).
        """
        obs, act, rew, next_obs, done = batch[:5]
        costs = batch[5] if len(batch) > 5 else None
        rew, done = rew.reshape(-1, 1), done.reshape(-1, 1)  # (B,) would broadcast to (B, B)
        alpha, log_alpha, cfg = self.alpha, self.log_alpha, self.config
        by_costs = cfg.critic_heads == "costs"
        if by_costs and (costs is None or costs.shape[-1] != cfg.n_costs):
            raise ValueError(f"critic_heads='costs' needs a batch with {cfg.n_costs} costs per "
                             f"transition (ReplayBuffer(..., n_costs={cfg.n_costs}))")

        # --- critics
        if cfg.gamma == 0.0:
            y = rew
        else:
            with torch.no_grad():
                next_a, next_logp = self.actor.sample(next_obs, self.generator)
                q1_t, q2_t = self.targets if self.targets is not None else (self.critic1,
                                                                            self.critic2)
                next_sa = torch.cat([next_obs, next_a], dim=-1)
                soft_v = (torch.min(self.critic_values(q1_t(next_sa))[0],
                                    self.critic_values(q2_t(next_sa))[0]) - alpha * next_logp)
                y = rew + cfg.gamma * (1.0 - done) * soft_v
        sa = torch.cat([obs, act], dim=-1)
        (q1, c1), (q2, c2) = self.critic_values(self.critic1(sa)), self.critic_values(
            self.critic2(sa))
        critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        if by_costs and cfg.critic_cost_weight > 0:
            e = cfg.critic_cost_eps
            log_c = torch.log(costs.clamp(min=0.0) + e)
            critic_loss = critic_loss + cfg.critic_cost_weight * (
                F.mse_loss(torch.log(c1 + e), log_c) + F.mse_loss(torch.log(c2 + e), log_c))
        self._check(critic_loss, "critic_loss")
        self.critic_flat.grad.zero_()  # in place: the parameters' grads are views of it
        critic_loss.backward()
        self.critic_opt.step()

        if (self.n_updates + 1) % cfg.actor_delay == 0:
            mean_logp = self._actor_step(obs, alpha, act, y)
        else:  # delayed: the info reports the last actor step
            mean_logp = math.nan
        if self.targets is not None:
            with torch.no_grad():
                self.target_flat.lerp_(self.critic_flat, cfg.tau)  # Polyak average
        self.n_updates += 1

        if not return_info:
            return None
        nan = torch.full((), math.nan, device=self.device)
        actor_loss, q_pi, logp = self._last_actor or (nan, nan, nan)
        *values, last_logp = torch.stack([critic_loss.detach(), actor_loss, q1.detach().mean(),
                                          q2.detach().mean(), q_pi.mean(), logp.mean()]).tolist()
        info = dict(zip(("critic_loss", "actor_loss", "q1_mean", "q2_mean", "q_pi_mean"),
                        values, strict=True))  # one sync
        if math.isnan(mean_logp):
            mean_logp = last_logp
        alpha_loss = -log_alpha * (mean_logp + self.target_entropy) if cfg.autotune else 0.0
        return info | {"alpha": alpha, "alpha_loss": alpha_loss, "entropy": -mean_logp}

    def _actor_step(self, obs: torch.Tensor, alpha: float, act: torch.Tensor | None = None,
                    y: torch.Tensor | None = None) -> float:
        """The actor's and the temperature's step of :meth:`update`, against the freshly
        updated critics; returns E[log pi] as a float when autotuned (else NaN). ``act`` and
        the critic target ``y`` of the minibatch are needed only for self-imitation."""
        cfg = self.config
        a_pi, logp = self.actor.sample(obs, self.generator)
        sa_pi = torch.cat([obs, a_pi], dim=-1)
        with _frozen(self.critic_params):  # the graph then carries no critic weight grads
            q1_pi, q2_pi = self.twin_q(sa_pi)
            q_pi = (torch.min(q1_pi, q2_pi) if cfg.actor_q == "min"
                    else torch.add(q1_pi, q2_pi).mul_(0.5))
        actor_loss = (alpha * logp - q_pi).mean()
        if cfg.sil_weight > 0 and act is not None:
            actor_loss = actor_loss + cfg.sil_weight * self._self_imitation(obs, act, y)
        self._check(actor_loss, "actor_loss", stepped=("critic",))
        self.actor_flat.grad.zero_()
        actor_loss.backward()
        self.actor_opt.step()
        self._last_actor = (actor_loss.detach(), q_pi.detach(), logp.detach())  # no sync

        mean_logp = logp.detach().mean().item() if cfg.autotune else math.nan
        if cfg.autotune:
            self.log_alpha = self.alpha_opt.step(self.log_alpha,
                                                 -(mean_logp + self.target_entropy))
        return mean_logp

    def _self_imitation(self, obs: torch.Tensor, act: torch.Tensor, y: torch.Tensor
                        ) -> torch.Tensor:
        """E[(y - Qbar(s, mu(s)))+ |mu(s) - a|^2] (SACConfig.sil_weight); the advantage is a
        constant weight, only mu(s) carries gradients."""
        mu = self.actor.deterministic(obs)
        with torch.no_grad():
            sa_mu = torch.cat([obs, mu], dim=-1)
            q1_mu, q2_mu = self.twin_q(sa_mu)
            q_mu = 0.5 * (q1_mu + q2_mu)
            adv = (y - q_mu).clamp_(min=0.0)
        return (adv * (mu - act).square().sum(-1, keepdim=True)).mean()

    # ------------------------------------------------------------------ checkpoint

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (deep copy) of everything needed to continue bit-exactly.

        The replay buffer is saved apart (:meth:`ReplayBuffer.state_dict`). A copy, because
        module state dicts alias the live parameters, which later updates change in place.
        """
        state = {
            "config": asdict(self.config), "obs_dim": self.obs_dim, "act_dim": self.act_dim,
            "actor": self.actor.state_dict(), "critic1": self.critic1.state_dict(),
            "critic2": self.critic2.state_dict(), "log_alpha": self.log_alpha,
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict(),
            "generator": self.generator.get_state(), "n_updates": self.n_updates,
            "target_entropy": self.target_entropy,
            # what a delayed update reports (its last actor step), so a resumed run's infos
            # match an uninterrupted one's
            "last_actor": self._last_actor,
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
        self.log_alpha = float(state["log_alpha"])
        self.alpha_opt.load_state_dict(state["alpha_opt"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.generator.set_state(state["generator"])
        self.n_updates = int(state["n_updates"])
        self.target_entropy = float(state.get("target_entropy", self.target_entropy_start))
        last = state.get("last_actor")  # absent from checkpoints before actor_delay
        self._last_actor = None if last is None else tuple(t.to(self.device) for t in last)

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> SAC:
        """Rebuild an agent (same config) from :meth:`state_dict`."""
        agent = cls(state["obs_dim"], state["act_dim"], SACConfig(**state["config"]))
        agent.load_state_dict(state)
        return agent
