"""Advantage Actor-Critic (A2C), the report's Algorithm 2, on one environment.

One update per finished episode. The critic V regresses the n-step target
Q_n(s_t, a_t) = sum_{k<n} gamma^k r_{t+k} + gamma^n V(s_{t+n}), held constant; the actor follows
the advantage A_n = Q_n - V(s_t), with no gradient through it.
"""

import argparse

import torch
from torch import nn
from torch.distributions import Categorical

import common


def losses(policy: nn.Module, value: nn.Module, episode: common.Episode,
           args: argparse.Namespace) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Actor loss and critic loss (scalars) of one episode, and the policy's entropy per step (T,)."""
    observations = torch.from_numpy(episode.observations)  # (T + 1, obs_dim): s_0 .. s_T
    actions = torch.from_numpy(episode.actions)  # (T,)

    # Critic: V(s_0) .. V(s_T) in one pass, then the n-step targets from detached values.
    values = value(observations).squeeze(-1)
    q_n = torch.from_numpy(common.n_step_targets(
        episode.rewards, values.detach().numpy(), args.gamma, args.n_step, episode.terminated,
    )).float()
    value_loss = ((q_n - values[:-1]) ** 2).sum()

    # Actor: weight each log pi(a_t|s_t) by the advantage A_n = Q_n - V(s_t).
    dist = Categorical(logits=policy(observations[:-1]))
    advantages = q_n - values[:-1].detach()
    policy_loss = -(advantages * dist.log_prob(actions)).sum()
    return policy_loss, value_loss, dist.entropy()


def train(args: argparse.Namespace, run: common.Run) -> None:
    # Networks: policy pi_theta(a|s) and critic V_phi(s). One Adam over both is one Adam for each
    # (Adam's update of a parameter depends on that parameter's gradient alone); fused is the same
    # update in one kernel, faster on CPU.
    policy = common.policy_network(run.obs_dim, run.n_actions, args.hidden_size)
    value = common.value_network(run.obs_dim, args.hidden_size)
    optimizer = torch.optim.Adam([*policy.parameters(), *value.parameters()], lr=args.lr, fused=True)
    run.track(policy=policy, value=value, optimizer=optimizer)
    sampler = common.FastPolicy(policy)

    # Each episode is a whole trace s_0, a_0, r_0, ..., s_T sampled with the current policy.
    for episode in run.episodes(sampler):
        policy_loss, value_loss, entropy = losses(policy, value, episode, args)
        optimizer.zero_grad()
        (policy_loss + value_loss).backward()
        optimizer.step()
        run.log(policy_loss=policy_loss.item(), value_loss=value_loss.item(),
                entropy=entropy.mean().item())


def parser() -> common.ArgumentParser:
    """The command line: the shared flags and the critic's n-step depth."""
    return common.build_parser("a2c", __doc__, n_step=True)


if __name__ == "__main__":
    common.main(train, parser())
