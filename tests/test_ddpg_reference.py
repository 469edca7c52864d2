"""The learner's fast update computes the same thing as a textbook one.

The reference below is DDPG written the plain way: per-tensor Adam, autograd
over every parameter, one lerp per target tensor. The learner's update (fused
Adam, no critic weight gradients in the actor step, one multi-tensor lerp)
must leave every network, target and optimiser moment where the reference
does.
"""

import copy

import numpy as np
import torch
import torch.nn.functional as F

from curiosity_mapper.learner.config import DDPGConfig
from curiosity_mapper.learner.ddpg import DDPG, Batch

OBS = 87


def reference_update(nets, opts, b: Batch, cfg: DDPGConfig) -> None:
    actor, critic, actor_t, critic_t = nets
    actor_opt, critic_opt = opts
    with torch.no_grad():
        next_q = critic_t(b.next_obs, actor_t(b.next_obs))
        target = b.reward + b.discount * (1 - b.terminated) * next_q
    loss = F.mse_loss(critic(b.obs, b.action), target)
    critic_opt.zero_grad()
    loss.backward()
    critic_opt.step()
    z = actor.pre_activation(b.obs)
    actor_loss = -critic(b.obs, actor.squash(z)).mean()
    actor_opt.zero_grad()
    (actor_loss + cfg.preactivation_penalty * z.pow(2).mean()).backward()
    actor_opt.step()
    with torch.no_grad():
        for net, tgt in ((actor, actor_t), (critic, critic_t)):
            for p, tp in zip(net.parameters(), tgt.parameters(), strict=True):
                tp.copy_(tp + cfg.tau * (p - tp))


def _networks(agent: DDPG) -> list:
    """Online networks, then their targets."""
    return [agent.actor, agent.critic, agent.actor_target, agent.critic_target]


def test_the_fast_update_matches_the_textbook_one():
    cfg = DDPGConfig(hidden=48, layers=3, batch_size=32)
    scale = np.linspace(0.5, 4.0, OBS).astype(np.float32)
    agent = DDPG(cfg, OBS, scale, seed=3)
    nets = [copy.deepcopy(m) for m in _networks(agent)]
    opts = (
        torch.optim.Adam(nets[0].parameters(), lr=cfg.actor_lr, foreach=False),
        torch.optim.Adam(nets[1].parameters(), lr=cfg.critic_lr, foreach=False),
    )
    gen = torch.Generator().manual_seed(0)
    for _ in range(12):
        b = Batch(
            torch.randn(32, OBS, generator=gen) * 3,
            torch.rand(32, 2, generator=gen),
            torch.randn(32, generator=gen),
            torch.randn(32, OBS, generator=gen) * 3,
            (torch.rand(32, generator=gen) < 0.2).float(),
            torch.full((32,), cfg.gamma**3),
        )
        agent.update(b)
        reference_update(nets, opts, b, cfg)
    ours = _networks(agent)
    for k, (mine, ref) in enumerate(zip(ours, nets, strict=True)):
        for (name, p), q in zip(mine.named_parameters(), ref.parameters(), strict=True):
            torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-6, msg=name)
            assert p.requires_grad == (k < 2)  # the actor step froze the critic only for itself
    for mine, ref in zip((agent.actor_opt, agent.critic_opt), opts, strict=True):
        for p, q in zip(mine.param_groups[0]["params"], ref.param_groups[0]["params"], strict=True):
            torch.testing.assert_close(mine.state[p]["exp_avg_sq"], ref.state[q]["exp_avg_sq"])
    assert agent.critic.first.weight.grad is not None  # the critic still learned


def test_a_checkpoint_of_the_unfused_optimiser_resumes_fused():
    """Checkpoints written before the optimiser was fused load and train on."""
    cfg = DDPGConfig(hidden=16, layers=3, batch_size=8)
    old = DDPG(cfg, OBS, np.ones(OBS, np.float32))
    old.actor_opt = torch.optim.Adam(old.actor.parameters(), lr=cfg.actor_lr, foreach=False)
    old.critic_opt = torch.optim.Adam(old.critic.parameters(), lr=cfg.critic_lr, foreach=False)
    b = Batch(
        torch.randn(8, OBS), torch.rand(8, 2), torch.randn(8), torch.randn(8, OBS), torch.zeros(8)
    )
    old.update(b)
    new = DDPG(cfg, OBS, np.ones(OBS, np.float32))
    new.load_state_dict(old.state_dict())
    assert all(g["fused"] for g in new.actor_opt.param_groups + new.critic_opt.param_groups)
    before = new.actor.head.weight.detach().clone()
    new.update(b)
    assert not torch.equal(before, new.actor.head.weight) and new.updates == 2
