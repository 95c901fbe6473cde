"""Encoder pre-training of Algorithm 1: SMART's three self-supervised objectives, simplified.

Algorithm 1 first pre-trains the MDI encoder with the objectives of SMART (Sun et al., ICLR 2023), then
trains the decoder on the action loss (Eq. 16). Each objective is one function a notebook can call alone;
all read the encoder outputs (H_bar^S, H_bar^A) of :meth:`cgm_lite.mdi.cgm.CGM.encode` and small heads
(:class:`PretrainHeads`) that are thrown away after pre-training.

1. ``forward_dynamics_loss``: predict the embedding of s_{t+1} from (H_bar^S_t, H_bar^A_t). H_bar^A_t
   has seen s_<=t and a_<=t but not s_{t+1}. Simplification: SMART's target is a momentum encoder's
   embedding; ours is a stop-gradient copy of the model's own state embedding (momentum 0), compared
   after L2 normalisation (2 - 2 cos), so the encoder cannot win by shrinking the embedding to zero.
2. ``inverse_dynamics_loss``: predict a_t from (H_bar^S_t, H_bar^S_{t+1}). SMART hides a_t from s_{t+1}
   with a special attention mask (one per t); we hide *all* action tokens (replaced by the model's
   learned mask token), which needs one encoder pass instead of K and hides a_t all the same.
3. ``masked_hindsight_loss``: hide k random action tokens per window and predict them from H_bar^A_t with
   the time rule lifted in the inter-modal attention (``causal=False``: hindsight, future states and
   actions visible). The convolutions stay causal. SMART grows the masking over training; we grow k
   linearly from 1 to K (:func:`mask_count`).

``pretrain_losses`` returns all three and their mean (SMART's total). Only windows' real tokens count.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from cgm_lite.config import MDIConfig
from cgm_lite.layers import mlp
from cgm_lite.mdi.cgm import CGM, action_loss


class PretrainHeads(nn.Module):
    """The prediction heads of the three objectives (used in pre-training only)."""

    def __init__(self, cfg: MDIConfig):
        super().__init__()
        d = cfg.embed_dim
        self.forward_dynamics = mlp(2 * d, d, 1, d)
        self.inverse_dynamics = mlp(2 * d, d, 1, cfg.act_dim, tanh=True)
        self.hindsight = mlp(d, d, 1, cfg.act_dim, tanh=True)


def encoder_parameters(model: CGM) -> list[nn.Parameter]:
    """The parameters Algorithm 1 pre-trains: everything but the decoder."""
    return [p for name, p in model.named_parameters() if not name.startswith("decoder.")]


def _check(model, batch):
    if not isinstance(model, CGM):
        raise ValueError(f"model must be a cgm_lite.mdi.cgm.CGM, got {type(model).__name__}")
    if batch.states.shape[1] < 2:
        raise ValueError("the dynamics objectives need windows of at least 2 steps")


def forward_dynamics_loss(model: CGM, heads: PretrainHeads, batch) -> torch.Tensor:
    """Objective 1: embedding of s_{t+1} from (H_bar^S_t, H_bar^A_t), normalised MSE (2 - 2 cos)."""
    _check(model, batch)
    hs, ha = model.encode(batch.states, batch.actions, batch.mask, batch.timesteps)
    pred = heads.forward_dynamics(torch.cat([hs[:, :-1], ha[:, :-1]], dim=-1))
    with torch.no_grad():
        target = model.embed_s(batch.states[:, 1:])
    err = (F.normalize(pred.float(), dim=-1) - F.normalize(target.float(), dim=-1)).pow(2).sum(-1)
    valid = (batch.mask[:, :-1] & batch.mask[:, 1:]).float()
    if valid.sum() == 0:
        raise ValueError("no window has two consecutive real steps")
    return (err * valid).sum() / valid.sum()


def inverse_dynamics_loss(model: CGM, heads: PretrainHeads, batch) -> torch.Tensor:
    """Objective 2: a_t from (H_bar^S_t, H_bar^S_{t+1}) with every action token hidden."""
    _check(model, batch)
    hide = torch.ones_like(batch.mask)
    hs, _ = model.encode(batch.states, batch.actions, batch.mask, batch.timesteps, hide_actions=hide)
    pred = heads.inverse_dynamics(torch.cat([hs[:, :-1], hs[:, 1:]], dim=-1))
    return action_loss(pred, batch.actions[:, :-1], batch.mask[:, :-1] & batch.mask[:, 1:])


def mask_count(step: int, total_steps: int, context: int) -> int:
    """k of masked hindsight control at ``step``: grows linearly from 1 (step 0) to ``context``."""
    if total_steps < 1 or not 0 <= step:
        raise ValueError(f"need step >= 0 and total_steps >= 1, got {step} and {total_steps}")
    return 1 + int((context - 1) * min(step, total_steps) / total_steps)


def random_action_mask(mask: torch.Tensor, k: int, generator: torch.Generator | None = None):
    """Bool (B, K): k random real steps per window (all of them if a window has fewer than k)."""
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    scores = torch.rand(mask.shape, generator=generator, device=mask.device)
    scores = scores.masked_fill(~mask, float("inf"))            # padding is never chosen
    rank = scores.argsort(dim=1).argsort(dim=1)                  # 0 = smallest score
    return (rank < k) & mask


def masked_hindsight_loss(model: CGM, heads: PretrainHeads, batch, k: int,
                          generator: torch.Generator | None = None) -> torch.Tensor:
    """Objective 3: hide k random actions, predict them from H_bar^A_t with bidirectional attention."""
    _check(model, batch)
    hide = random_action_mask(batch.mask, k, generator)
    _, ha = model.encode(batch.states, batch.actions, batch.mask, batch.timesteps, hide_actions=hide,
                         causal=False)
    return action_loss(heads.hindsight(ha), batch.actions, hide)


def pretrain_losses(model: CGM, heads: PretrainHeads, batch, k: int,
                    generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
    """All three objectives and ``total`` = their mean (what Algorithm 1's pre-training minimises)."""
    out = {"forward_dynamics": forward_dynamics_loss(model, heads, batch),
           "inverse_dynamics": inverse_dynamics_loss(model, heads, batch),
           "masked_hindsight": masked_hindsight_loss(model, heads, batch, k, generator)}
    out["total"] = sum(out.values()) / 3
    return out
