"""A2C with an entropy bonus (the report's section 2.7), on one environment.

A2C (Algorithm 2) whose actor loss also subtracts beta * sum_t H(pi(.|s_t)), H the entropy of the
categorical policy: the bonus raises the objective, so minimising the loss keeps the policy from
collapsing early. (The report writes + beta * H and a Gaussian entropy; see the README.)
"""

import argparse

import torch
from torch import nn
from torch.distributions import Categorical

import common

ENTROPY_COEF = 0.01  # default beta; why this value: see the README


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

    # Actor: weight each log pi(a_t|s_t) by the advantage A_n = Q_n - V(s_t), and subtract the
    # entropy bonus beta * sum_t H(pi(.|s_t)): minimising the loss raises the entropy.
    dist = Categorical(logits=policy(observations[:-1]))
    advantages = q_n - values[:-1].detach()
    entropy = dist.entropy()
    policy_loss = -(advantages * dist.log_prob(actions)).sum() - args.entropy_coef * entropy.sum()
    return policy_loss, value_loss, entropy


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
    """The command line: the shared flags, the critic's n-step depth and beta."""
    return common.build_parser("a2c_entropy", __doc__, n_step=True, entropy_coef=ENTROPY_COEF)


if __name__ == "__main__":
    common.main(train, parser())
