"""Checkers for the exercises of notebook 06 (decoder and CGM): the decoder's forward pass from AE and
H_bar^S (Eq. 14-15), and the action loss over the real tokens (Eq. 16). Each names the likely mistakes:
the positions or the residual of Eq. 14 left out, no LayerNorm before the conv block, the MLP's two inputs
in the other order, padding that reaches the convolutions; for the loss, the squared error summed over the
action dimensions, padded tokens in the mean, or an unweighted mean of per-window means."""
from __future__ import annotations

import torch

from cgm_lite.exercises.answers import call, checker, compare
from cgm_lite.mdi.cgm import action_loss
from cgm_lite.mdi.decoder import AdvantageDecoder
from cgm_lite.mdi.dual_attention import sinusoidal_positions

# ----------------------------------------------------------------------------- the decoder (Eq. 14-15)


def decoder_mistakes(dec, ae, hs, mask) -> list:
    """(output, hint) of the likely wrong decoder passes (eval mode)."""
    K, d = ae.shape[1], dec.embed.out_features
    pe = sinusoidal_positions(torch.arange(K), d)
    with torch.no_grad():
        bar = dec.embed(ae) + pe
        return [(dec.mlp(torch.cat([dec.embed(ae) + dec.conv(dec.ln(dec.embed(ae)), mask), hs], -1)),
                 "add the positions first: AE_bar = Embed(AE) + PE (the sinusoids of Eq. 11)"),
                (dec.mlp(torch.cat([dec.conv(dec.ln(bar), mask), hs], -1)),
                 "Eq. 14 keeps the residual: AE_hat = Conv(LN(AE_bar)) + AE_bar"),
                (dec.mlp(torch.cat([bar + dec.conv(bar, mask), hs], -1)),
                 "the conv block reads LN(AE_bar): LayerNorm first (dec.ln)"),
                (dec.mlp(torch.cat([hs, bar + dec.conv(dec.ln(bar), mask)], -1)),
                 "the MLP reads the pair in the order (AE_hat_t, H_bar^S_t): concatenate AE_hat first"),
                (dec.mlp(torch.cat([bar + dec.conv(dec.ln(bar)), hs], -1)),
                 "pass the mask to the conv block (dec.conv(x, mask)): padded slots are zeroed before each "
                 "convolution")]


@checker
def check_decoder(fn) -> None:
    """Exercise 06.1: ``fn(dec, ae, hs, mask)`` -> predicted actions (B, K, act_dim) from the advantages
    ``ae`` (B, K, 1) and the encoder's state stream ``hs`` (B, K, d), with ``dec``'s own layers."""
    torch.manual_seed(0)
    for B, K, d, act_dim, pad in [(2, 8, 8, 3, 0), (3, 10, 16, 6, 3), (1, 5, 8, 1, 1)]:
        dec = AdvantageDecoder(d, act_dim, window=3).eval()
        ae, hs = torch.randn(B, K, 1), torch.randn(B, K, d)
        mask = None
        if pad:
            mask = torch.ones(B, K, dtype=torch.bool)
            mask[:, :pad] = False
            ae[:, :pad] = 30 * torch.randn(B, pad, 1)  # garbage in the padding
        case = f"AE {(B, K, 1)}, H_bar^S {(B, K, d)}" + (f", {pad} padded steps" if pad else "")
        with torch.no_grad():
            got = call(fn, dec, ae.clone(), hs.clone(), mask, what="decoder_forward")
            compare(got, dec(ae, hs, mask), case, decoder_mistakes(dec, ae, hs, mask), atol=1e-5)
    print("Correct: AE_bar = Embed(AE) + PE, AE_hat = Conv(LN(AE_bar)) + AE_bar, a_hat_t = MLP(AE_hat_t, "
          "H_bar^S_t), squashed into [-1, 1] by the MLP's tanh.")


# ----------------------------------------------------------------------------- the action loss (Eq. 16)


def loss_mistakes(pred, target, mask) -> list:
    """(output, hint) of the likely wrong masked losses."""
    err = (pred - target) ** 2
    m = mask.to(err.dtype)
    per_window = (err.mean(-1) * m).sum(1) / m.sum(1).clamp(min=1)
    return [((err.sum(-1) * m).sum() / m.sum(), "average the squared error over the action dimensions too "
                                                "(not their sum), so the loss does not grow with act_dim"),
            (err.mean(), "padded tokens (mask False) hold no action: leave them out of the mean"),
            ((err.mean(-1) * m).sum() / m.numel(), "divide by the number of REAL tokens, mask.sum(), not by "
                                                   "every slot"),
            (per_window.mean(), "one mean over all real tokens: a mean of per-window means weighs short "
                                "windows more")]


@checker
def check_action_loss(fn) -> None:
    """Exercise 06.2: ``fn(pred, target, mask)`` -> Eq. 16 averaged over the real (mask True) tokens."""
    g = torch.Generator().manual_seed(0)
    for B, K, A in [(1, 3, 1), (4, 5, 3), (2, 20, 6)]:
        pred, target = torch.randn(B, K, A, generator=g), torch.randn(B, K, A, generator=g)
        mask = torch.rand(B, K, generator=g) > 0.4
        mask[:, -1] = True
        mask[0, :-1] = False  # one window with a single real step
        got = call(fn, pred, target, mask, what="my_loss")
        compare(got, action_loss(pred, target, mask), f"pred and target {(B, K, A)}",
                loss_mistakes(pred, target, mask))
    print("Correct: padded tokens carry no action, so they must not enter the mean.")
