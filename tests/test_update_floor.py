"""bench.update_floor's stacked twin critics compute what the two critics compute, so its
timing compares the same arithmetic done in fewer operators."""

import pytest
import torch

from agents.sac import SAC, SACConfig
from bench.update_floor import StackedCritics


def _pair(**kw):
    return SAC(8, 9, SACConfig(critic2_hidden=(128, 64, 32), seed=3, **kw))


def test_stacked_critics_give_both_critics_q_and_gradients():
    agent = _pair()
    stacked = StackedCritics.from_critics(agent.critic1, agent.critic2)
    g = torch.Generator().manual_seed(0)
    sa = torch.randn(64, 17, generator=g).requires_grad_(True)
    q = stacked(sa)
    want = torch.stack([agent.critic1(sa), agent.critic2(sa)])
    # float32 sums in another order (baddbmm against addmm): a few ulps of O(1) values
    torch.testing.assert_close(q, want, rtol=1e-5, atol=1e-6)
    (g_stacked,) = torch.autograd.grad(q.sum(), sa)
    (g_two,) = torch.autograd.grad(want.sum(), sa)
    torch.testing.assert_close(g_stacked, g_two, rtol=1e-5, atol=1e-6)
    # and the two critics differ, so the check above compares two distinct outputs each
    assert not torch.allclose(want[0], want[1])


def test_stacked_critics_refuse_unequal_widths():
    agent = SAC(8, 9, SACConfig())  # the paper's 128-64-32 and 128-128-16
    with pytest.raises(ValueError, match="equal widths"):
        StackedCritics.from_critics(agent.critic1, agent.critic2)
