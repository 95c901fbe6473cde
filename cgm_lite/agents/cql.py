"""Conservative Q-Learning for continuous actions, CQL(H) (Kumar, Zhou, Tucker and Levine, NeurIPS 2020).

A soft actor-critic whose critics are pushed down on actions the data does not show and up on the ones
it does, so the policy cannot exploit over-estimated Q values outside the data:

    L_Q  = sum_i E[(Q_i(s, a) - y)^2] + alpha E[ T log sum_a' exp(Q_i(s, a') / T) - Q_i(s, a) ]
           y = r + gamma (1 - terminal) min_i Q_i_target(s', a'~pi(s'))        (no entropy in the backup)
    L_pi = E[ e^log_alpha_sac log pi(a~|s) - min_i Q_i(s, a~) ]                 (the critics held fixed)
    L_alpha_sac = -E[ log_alpha_sac (log pi(a~|s) + target_entropy) ]          (automatic entropy)

The log-sum-exp over a' is estimated by importance sampling with ``n_actions`` actions each from the
uniform distribution, pi(.|s) and pi(.|s') (CORL's ``cql_importance_sample``). The three terms use the
same batch and pre-update networks; detached inputs and frozen critics in L_pi make each train only its
own parameters, so one optimiser step on their sum is the three updates (the actor and the entropy
temperature at ``policy_lr_scale`` times the critics' learning rate, see ``optimizer_groups``).
Simplifications against CORL's code: no Lagrange variant, 2 x 256 networks like the other MLP agents
(CORL: 3 x 256; ``mlp.n_layers``), PyTorch's default initialisation unless ``cql.init = "corl"``
(:func:`init_corl`), and the actor's log-std offset a bias, not CORL's two learnt scalars.
"""
from __future__ import annotations

import contextlib
import copy
import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from cgm_lite.advantage.value import polyak_update
from cgm_lite.config import CQLConfig, MLPConfig, check_sized
from cgm_lite.layers import mlp

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


@contextlib.contextmanager
def frozen(*modules: nn.Module):
    """Parameters of ``modules`` take no gradient inside the block (the actor's loss must not train Q)."""
    params = [p for m in modules for p in m.parameters()]
    flags = [p.requires_grad for p in params]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, f in zip(params, flags):
            p.requires_grad_(f)


class TanhGaussianActor(nn.Module):
    """pi(a|s): a = tanh(u), u ~ N(mu(s), sigma(s)); log-probabilities with the tanh correction."""

    def __init__(self, cfg: MLPConfig):
        super().__init__()
        self.act_dim = cfg.act_dim
        self.net = mlp(cfg.obs_dim, cfg.hidden, cfg.n_layers, 2 * cfg.act_dim, cfg.dropout)

    def forward(self, states: torch.Tensor, n: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """A sampled action and its log-probability: (B, A), (B,); with ``n``: (B, n, A), (B, n)."""
        mu, log_std = self.net(states).chunk(2, dim=-1)
        std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()
        if n is not None:
            mu, std = mu.unsqueeze(1).expand(-1, n, -1), std.unsqueeze(1).expand(-1, n, -1)
        u = mu + std * torch.randn_like(mu)
        a = torch.tanh(u)
        logp = torch.distributions.Normal(mu, std).log_prob(u).sum(-1)
        # the tanh correction log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), stable when saturated
        logp = logp - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
        return a, logp

    def deterministic(self, states: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(states).chunk(2, dim=-1)[0])


@torch.no_grad()
def init_corl(actor: "TanhGaussianActor", critics: list[nn.Sequential]) -> None:
    """CORL's initialisation of its CQL networks. Critics: every hidden layer orthogonal with gain sqrt(2)
    and zero bias, the output layer orthogonal with gain 1e-2 and zero bias. Actor: PyTorch's default
    hidden layers, the output layer Xavier-uniform with gain 1e-2; its bias 0 on the means and -1 on the
    log-stds (CORL adds a learnt log-std offset that starts at -1): a new policy starts near a = 0 with
    std e^-1 before the tanh, not PyTorch's std of about 1."""
    for net in critics:
        *hidden, out = [m for m in net if isinstance(m, nn.Linear)]
        for lin in hidden:
            nn.init.orthogonal_(lin.weight, gain=math.sqrt(2.0))
            nn.init.zeros_(lin.bias)
        nn.init.orthogonal_(out.weight, gain=1e-2)
        nn.init.zeros_(out.bias)
    out = [m for m in actor.net if isinstance(m, nn.Linear)][-1]
    nn.init.xavier_uniform_(out.weight, gain=1e-2)
    out.bias[:actor.act_dim] = 0.0
    out.bias[actor.act_dim:] = -1.0


class CQL(nn.Module):
    """Twin Q with Polyak targets, a tanh-Gaussian actor and its entropy temperature; ``loss(batch)``."""

    def __init__(self, cfg: MLPConfig, cql: CQLConfig = CQLConfig()):
        super().__init__()
        check_sized(cfg, MLPConfig)
        self.cfg, self.cql = cfg, cql
        h, n, sa = cfg.hidden, cfg.n_layers, cfg.obs_dim + cfg.act_dim
        self.actor = TanhGaussianActor(cfg)
        self.q1, self.q2 = mlp(sa, h, n, 1), mlp(sa, h, n, 1)
        if cql.init == "corl":
            init_corl(self.actor, [self.q1, self.q2])
        self.q1_target = copy.deepcopy(self.q1).requires_grad_(False)
        self.q2_target = copy.deepcopy(self.q2).requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.zeros(()))  # SAC's entropy temperature, log scale
        self.target_entropy = -float(cfg.act_dim)

    def optimizer_groups(self) -> list[dict]:
        """The critics at the training learning rate; the actor and the temperature slower."""
        return [{"params": list(self.q1.parameters()) + list(self.q2.parameters())},
                {"params": list(self.actor.parameters()) + [self.log_alpha], "lr_scale": self.cql.policy_lr_scale}]

    @staticmethod
    def _q(net: nn.Module, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        if actions.dim() == 3:  # (B, n, A): the same state with n actions
            states = states.unsqueeze(1).expand(-1, actions.shape[1], -1)
        return net(torch.cat([states, actions], dim=-1)).squeeze(-1)

    def act(self, states: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        return self.actor.deterministic(states)

    def actor_losses(self, s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """L_pi (the critics frozen, the temperature detached) and L_alpha_sac (on detached log-probs)."""
        new_a, logp = self.actor(s)
        loss_alpha = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        with frozen(self.q1, self.q2):
            q_new = torch.minimum(self._q(self.q1, s, new_a), self._q(self.q2, s, new_a))
        return (self.log_alpha.exp().detach() * logp - q_new).mean(), loss_alpha

    @torch.no_grad()
    def td_target(self, batch) -> torch.Tensor:
        """y = r + gamma (1 - terminal) min_i Q_i_target(s', a'), a' ~ pi(s') (no entropy in the backup)."""
        next_a, _ = self.actor(batch.next_states)
        q_next = torch.minimum(self._q(self.q1_target, batch.next_states, next_a),
                               self._q(self.q2_target, batch.next_states, next_a))
        return batch.rewards + self.cql.gamma * (1.0 - batch.terminals) * q_next

    @torch.no_grad()
    def penalty_actions(self, batch) -> list[tuple[torch.Tensor, torch.Tensor | float]]:
        """The actions of the log-sum-exp and their log-densities: ``n_actions`` each from the uniform on
        [-1, 1]^A, pi(.|s) and pi(.|s') (importance sampling)."""
        c, s = self.cql, batch.states
        rand = s.new_empty(len(s), c.n_actions, self.cfg.act_dim).uniform_(-1.0, 1.0)
        cur, cur_logp = self.actor(s, c.n_actions)
        nxt, nxt_logp = self.actor(batch.next_states, c.n_actions)
        return [(rand, self.cfg.act_dim * math.log(0.5)), (nxt, nxt_logp), (cur, cur_logp)]

    def conservative_gap(self, q: nn.Module, s, a, samples) -> torch.Tensor:
        """CQL(H)'s penalty for one critic: E[ T log sum_a' exp(Q(s, a') / T) - Q(s, a) ], the sum over
        a' estimated by importance sampling (each sampled Q minus its action's log-density)."""
        c = self.cql
        cat = torch.cat([self._q(q, s, acts) - logp for acts, logp in samples], dim=1)
        return (c.temperature * torch.logsumexp(cat / c.temperature, dim=1) - self._q(q, s, a)).mean()

    def losses(self, batch) -> dict[str, torch.Tensor]:
        """L_Q (TD error + alpha x the conservative gap, both critics), L_pi, L_alpha_sac."""
        s, a = batch.states, batch.actions
        loss_pi, loss_alpha = self.actor_losses(s)
        y = self.td_target(batch)
        samples = self.penalty_actions(batch)
        loss_q, gaps = 0.0, []
        for q in (self.q1, self.q2):
            gap = self.conservative_gap(q, s, a, samples)
            loss_q = loss_q + (self._q(q, s, a) - y).pow(2).mean() + self.cql.alpha * gap
            gaps.append(gap.detach())
        return {"q": loss_q, "policy": loss_pi, "alpha": loss_alpha, "cql_gap": sum(gaps) / 2,
                "entropy_temperature": self.log_alpha.exp().detach()}

    def loss(self, batch) -> torch.Tensor:
        with torch.autocast("cpu", enabled=False):  # log-densities and log-sum-exp need fp32 (bf16: NaN)
            parts = self.losses(batch)
        return parts["q"] + parts["policy"] + parts["alpha"]

    @torch.no_grad()
    def after_update(self) -> None:
        polyak_update(self.q1_target, self.q1, self.cql.tau)
        polyak_update(self.q2_target, self.q2, self.cql.tau)
