"""Implicit Q-Learning (Kostrikov, Nair and Levine, ICLR 2022): the natural neighbour of CGM's advantage module.

Both fit V(s) by expectile regression (the same loss as the paper's Eq. 4, ``expectile_loss``); they differ
in what they do with it. CGM relabels the data with advantages and conditions a sequence model on them;
IQL extracts a policy by advantage-weighted regression:

    L_V  = E[ L_tau(Q_target(s, a) - V(s)) ]                       expectile tau (IQL's 0.7) of Q over a
    L_Q  = E[ (r + gamma (1 - terminal) V(s') - Q_i(s, a))^2 ]     twin Q_1, Q_2; Polyak targets
    L_pi = E[ exp(beta (Q_target(s, a) - V(s))) ||pi(s) - a||^2 ]   weights clipped at max_weight

All three are computed from the same batch and the same (pre-update) networks and summed; the stop-
gradients make each term train only its own network, so one Adam step on the sum is three separate Adam
steps (equal learning rates, as in the published settings). The policy is deterministic (CORL's
``iql_deterministic``; its MuJoCo configs set it false: a Gaussian policy), tanh-squashed into MuJoCo's
action box. The IQL paper and CORL decay the actor's learning rate with a cosine schedule over their 1M
updates; ``IQLConfig.actor_schedule = "cosine"`` does so over this run's (``optimizer_groups``); the
lesson recipe keeps the constant rate (every trial of the grids was trained so).
"""
from __future__ import annotations

import copy

import torch
import torch.nn as nn

from cgm_lite.advantage.expectile import expectile_loss
from cgm_lite.advantage.value import polyak_update
from cgm_lite.config import IQLConfig, MLPConfig, check_sized
from cgm_lite.layers import mlp


class IQL(nn.Module):
    """V(s), twin Q(s, a) with Polyak targets, and pi(s); ``loss(batch)`` is L_V + L_Q + L_pi."""

    def __init__(self, cfg: MLPConfig, iql: IQLConfig = IQLConfig()):
        super().__init__()
        check_sized(cfg, MLPConfig)
        self.cfg, self.iql = cfg, iql
        h, n = cfg.hidden, cfg.n_layers
        self.v = mlp(cfg.obs_dim, h, n, 1)
        self.q1 = mlp(cfg.obs_dim + cfg.act_dim, h, n, 1)
        self.q2 = mlp(cfg.obs_dim + cfg.act_dim, h, n, 1)
        self.q1_target = copy.deepcopy(self.q1).requires_grad_(False)
        self.q2_target = copy.deepcopy(self.q2).requires_grad_(False)
        self.policy = mlp(cfg.obs_dim, h, n, cfg.act_dim, cfg.dropout, tanh=True)

    def optimizer_groups(self) -> list[dict]:
        """V and the twin Q at the training rate; the policy too, with ``iql.actor_schedule``."""
        return [{"params": list(self.v.parameters()) + list(self.q1.parameters()) + list(self.q2.parameters())},
                {"params": list(self.policy.parameters()), "schedule": self.iql.actor_schedule}]

    def value(self, states: torch.Tensor) -> torch.Tensor:
        return self.v(states).squeeze(-1)

    def q(self, states, actions, target: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        sa = torch.cat([states, actions], dim=-1)
        q1, q2 = (self.q1_target, self.q2_target) if target else (self.q1, self.q2)
        return q1(sa).squeeze(-1), q2(sa).squeeze(-1)

    def act(self, states: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        return self.policy(states)

    def value_loss(self, batch) -> tuple[torch.Tensor, torch.Tensor]:
        """L_V = E[L_tau(Q_target(s, a) - V(s))] (the expectile loss of the paper's Eq. 4). Also returns the
        advantage Q_target - V (without gradient) that weighs the policy."""
        with torch.no_grad():
            q_t = torch.minimum(*self.q(batch.states, batch.actions, target=True))
        adv = q_t - self.value(batch.states)
        return expectile_loss(adv, self.iql.expectile).mean(), adv.detach()

    def q_loss(self, batch) -> torch.Tensor:
        """L_Q = sum_i E[(r + gamma (1 - terminal) V(s') - Q_i(s, a))^2] / 2 (no max over actions: V(s')
        is the expectile, which is what keeps IQL in the data's support)."""
        with torch.no_grad():
            y = batch.rewards + self.iql.gamma * (1.0 - batch.terminals) * self.value(batch.next_states)
        q1, q2 = self.q(batch.states, batch.actions)
        return 0.5 * ((q1 - y).pow(2).mean() + (q2 - y).pow(2).mean())

    def policy_loss(self, batch, adv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """L_pi = E[exp(beta A) ||pi(s) - a||^2], weights clipped at max_weight (advantage-weighted
        regression, deterministic policy). Returns the loss and the weights."""
        weights = torch.exp(self.iql.beta * adv).clamp(max=self.iql.max_weight)
        return (weights * (self.policy(batch.states) - batch.actions).pow(2).sum(-1)).mean(), weights

    def losses(self, batch) -> dict[str, torch.Tensor]:
        """The three terms (each trains one network) and the advantage weights' mean."""
        loss_v, adv = self.value_loss(batch)
        loss_q = self.q_loss(batch)
        loss_pi, weights = self.policy_loss(batch, adv)
        return {"v": loss_v, "q": loss_q, "policy": loss_pi, "weight_mean": weights.mean()}

    def loss(self, batch) -> torch.Tensor:
        with torch.autocast("cpu", enabled=False):  # exp(beta * advantage) is too coarse in bf16
            parts = self.losses(batch)
        return parts["v"] + parts["q"] + parts["policy"]

    @torch.no_grad()
    def after_update(self) -> None:
        """Polyak averaging of the target Q networks (the same Eq. 5 as V's target in CGM)."""
        polyak_update(self.q1_target, self.q1, self.iql.tau)
        polyak_update(self.q2_target, self.q2, self.iql.tau)
