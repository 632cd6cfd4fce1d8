"""REINFORCE, the report's section 2.2, on one environment.

One update per finished episode: the policy gradient with the Monte-Carlo reward-to-go
G_t = sum_{k>=0} gamma^k r_{t+k} as the weight of log pi(a_t|s_t). No critic, no baseline.
"""

import argparse

import torch
from torch import nn
from torch.distributions import Categorical

import common


def losses(policy: nn.Module, episode: common.Episode,
           args: argparse.Namespace) -> tuple[torch.Tensor, torch.Tensor]:
    """Policy loss (scalar) of one episode, and the policy's entropy per step (T,)."""
    observations = torch.from_numpy(episode.observations)  # (T + 1, obs_dim): s_0 .. s_T
    actions = torch.from_numpy(episode.actions)  # (T,)

    # Monte-Carlo estimate of Q(s_t, a_t): the discounted reward-to-go G_t.
    returns = torch.from_numpy(common.discounted_returns(episode.rewards, args.gamma)).float()

    # Policy gradient: weight each log pi(a_t|s_t) by G_t.
    dist = Categorical(logits=policy(observations[:-1]))
    policy_loss = -(returns * dist.log_prob(actions)).sum()
    return policy_loss, dist.entropy()


def train(args: argparse.Namespace, run: common.Run) -> None:
    # Network: policy pi_theta(a|s); fused Adam is the usual Adam update in one kernel, faster on CPU.
    policy = common.policy_network(run.obs_dim, run.n_actions, args.hidden_size)
    optimizer = torch.optim.Adam(policy.parameters(), lr=args.lr, fused=True)
    run.track(policy=policy, optimizer=optimizer)
    sampler = common.FastPolicy(policy)

    # Each episode is a whole trace s_0, a_0, r_0, ..., s_T sampled with the current policy.
    for episode in run.episodes(sampler):
        policy_loss, entropy = losses(policy, episode, args)
        optimizer.zero_grad()
        policy_loss.backward()
        optimizer.step()
        run.log(policy_loss=policy_loss.item(), entropy=entropy.mean().item())


def parser() -> common.ArgumentParser:
    """The command line: the shared flags."""
    return common.build_parser("reinforce", __doc__)


if __name__ == "__main__":
    common.main(train, parser())
