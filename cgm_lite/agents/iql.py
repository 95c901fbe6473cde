"""Implicit Q-Learning (Kostrikov, Nair and Levine, ICLR 2022): the natural neighbour of CGM's advantage module.

Both fit V(s) by expectile regression (the same loss as the paper's Eq. 4, ``expectile_loss``); they differ
in what they do with it. CGM relabels the data with advantages and conditions a sequence model on them;
IQL extracts a policy by advantage-weighted regression:

    L_V  = E[ L_tau(Q_target(s, a) - V(s)) ]                       expectile tau (IQL's 0.7) of Q over a
    L_Q  = E[ (r + gamma (1 - terminal) V(s') - Q_i(s, a))^2 ]     twin Q_1, Q_2; Polyak targets
    L_pi = E[ exp(beta (Q_target(s, a) - V(s))) ||pi(s) - a||^2 ]   weights clipped at max_weight

All three are computed from the same batch and the same (pre-update) networks and summed; the stop-
gradients make each term train only its own network, so one Adam step on the sum is three separate Adam
steps (equal learning rates, as in the published settings). The policy is deterministic (CORL's MuJoCo
configs: ``iql_deterministic``), tanh-squashed into MuJoCo's action box.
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

    def value(self, states: torch.Tensor) -> torch.Tensor:
        return self.v(states).squeeze(-1)

    def q(self, states, actions, target: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        sa = torch.cat([states, actions], dim=-1)
        q1, q2 = (self.q1_target, self.q2_target) if target else (self.q1, self.q2)
        return q1(sa).squeeze(-1), q2(sa).squeeze(-1)

    def act(self, states: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        return self.policy(states)

    def losses(self, batch) -> dict[str, torch.Tensor]:
        """The three terms (each trains one network) and the advantage weights' mean."""
        c = self.iql
        with torch.no_grad():
            q_t = torch.minimum(*self.q(batch.states, batch.actions, target=True))
            next_v = self.value(batch.next_states)
            y = batch.rewards + c.gamma * (1.0 - batch.terminals) * next_v
        v = self.value(batch.states)
        adv = q_t - v
        loss_v = expectile_loss(adv, c.expectile).mean()
        q1, q2 = self.q(batch.states, batch.actions)
        loss_q = 0.5 * ((q1 - y).pow(2).mean() + (q2 - y).pow(2).mean())
        weights = torch.exp(c.beta * adv.detach()).clamp(max=c.max_weight)
        loss_pi = (weights * (self.policy(batch.states) - batch.actions).pow(2).sum(-1)).mean()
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
