"""Checkers for the exercises of notebook 04 (the ConvFormer): the causal depthwise convolution (Eq. 9),
the block's forward pass (Eq. 10), and the receptive field of a stack, measured by perturbing the
library's blocks. Each names the likely mistakes: Eq. 9 as printed (it looks forward), centred padding, the
filter read backwards, a missing bias; a missing residual, LayerNorm after the residual, a missing ReLU,
padding that reaches a convolution; the current step or a block's second convolution left out."""
from __future__ import annotations

import torch
import torch.nn.functional as F

from cgm_lite.exercises.answers import call, checker, compare
from cgm_lite.mdi.convformer import ConvFormerBlock, depthwise_causal_conv

# ----------------------------------------------------------------------------- the causal convolution (Eq. 9)


def _shifted_conv(x, w, b, left: int):
    """Depthwise convolution with ``left`` zeros before and L-1-left after: y_i = sum_j w_j x_{i+j-left}."""
    C, L = w.shape
    xt = F.pad(x.transpose(1, 2), (left, L - 1 - left))
    return F.conv1d(xt, w.view(C, 1, L), b, groups=C).transpose(1, 2)


def conv_mistakes(x, w, b) -> list:
    """(output, hint) of the likely wrong causal convolutions."""
    C, L = w.shape
    return [(_shifted_conv(x, w, b, 0), "that is Eq. 9 as printed, y_i = sum_j w_j x_{i+j}: it reads the "
                                        "future; shift the window back by L - 1 so it ends at step i"),
            (_shifted_conv(x, w, b, (L - 1) // 2), "that is a centred window: a causal output may read only "
                                                  "steps i-L+1 .. i (pad L-1 zeros on the left only)"),
            (_shifted_conv(x, w.flip(-1), b, L - 1), "the filter is read backwards: w_{L-1} multiplies the "
                                                     "current step x_i and w_0 the oldest, x_{i-L+1}"),
            (_shifted_conv(x, w, None, L - 1), "add the bias b (one number per channel)")]


@checker
def check_causal_conv(fn) -> None:
    """Exercise 04.1: ``fn(x, w, b)`` -> y (B, K, C), the depthwise causal convolution of x (B, K, C) with
    one filter w[c] (C, L) and bias b[c] per channel: y[:, i, c] = b_c + sum_j w[c, j] x[:, i+j-(L-1), c]."""
    g = torch.Generator().manual_seed(0)
    for B, K, C, L in [(1, 8, 1, 3), (2, 10, 4, 6), (3, 5, 2, 5), (1, 4, 3, 1)]:
        x, w, b = torch.randn(B, K, C, generator=g), torch.randn(C, L, generator=g), torch.randn(C, generator=g)
        got = call(fn, x.clone(), w.clone(), b.clone(), what="causal_conv")
        compare(got, depthwise_causal_conv(x, w.view(C, 1, L), b), f"x {(B, K, C)} and a window L = {L}",
                conv_mistakes(x, w, b))
    print("Correct: output i reads x_{i-L+1} .. x_i, zeros before the first step, one filter per channel.")


# ----------------------------------------------------------------------------- the block (Eq. 10)


def _conv_block(blk, h, mask, relu=True, zero_padding=True):
    K = h.shape[1]
    for conv in blk.conv.convs:
        if zero_padding and mask is not None:
            h = h * mask.unsqueeze(-1)
        h = depthwise_causal_conv(h, conv.weight, conv.bias)
        h = torch.relu(h) if relu else h
    return h


def block_mistakes(blk, X, mask) -> list:
    """(output, hint) of the likely wrong forward passes of a ConvFormer block (eval mode)."""
    with torch.no_grad():
        conv = _conv_block(blk, blk.ln1(X), mask)
        Z1 = X + conv
        post_z1 = blk.ln1(X + _conv_block(blk, X, mask))
        return [(conv + blk.ffn(blk.ln2(conv)), "the conv block needs its residual: Z1 = X + ConvBlock(LN(X))"),
                (blk.ffn(blk.ln2(Z1)), "the FFN needs its residual: H = Z1 + FFN(LN(Z1))"),
                (post_z1 + blk.ffn(blk.ln2(post_z1)), "the LayerNorm comes before the conv block (pre-norm): "
                                                      "Z1 = X + ConvBlock(LN(X)), not LN(X + ConvBlock(X))"),
                (X + _conv_block(blk, blk.ln1(X), mask, relu=False) +
                 blk.ffn(blk.ln2(X + _conv_block(blk, blk.ln1(X), mask, relu=False))),
                 "each of the two convolutions is followed by a ReLU"),
                (X + _conv_block(blk, blk.ln1(X), mask, zero_padding=False) +
                 blk.ffn(blk.ln2(X + _conv_block(blk, blk.ln1(X), mask, zero_padding=False))),
                 "zero the padded slots (mask False) before EACH convolution, or their content reaches the "
                 "real steps")]


@checker
def check_convformer_block(fn) -> None:
    """Exercise 04.2: ``fn(blk, X, mask)`` -> H (B, K, d), Eq. 10 computed from ``blk``'s own layers
    (``blk.ln1``, ``blk.conv.convs``, ``blk.ln2``, ``blk.ffn``), in eval mode; ``mask`` (B, K) bool or None."""
    torch.manual_seed(0)
    for B, K, d, L, pad in [(2, 8, 4, 3, 0), (3, 10, 8, 6, 4), (1, 6, 4, 2, 2)]:
        blk = ConvFormerBlock(d, window=L, dropout=0.1).eval()
        X = torch.randn(B, K, d)
        mask = None
        if pad:
            mask = torch.ones(B, K, dtype=torch.bool)
            mask[:, :pad] = False
            X[:, :pad] = 50 * torch.randn(B, pad, d)  # garbage in the padding, as a left-padded window holds
        case = f"X {(B, K, d)}, window {L}" + (f", {pad} padded steps on the left" if pad else ", no padding")
        with torch.no_grad():
            got = call(fn, blk, X.clone(), mask, what="convformer_block")
            want = blk(X, mask)
        compare(got, want, case, block_mistakes(blk, X, mask), atol=1e-4)
    print("Correct: Z1 = X + ConvBlock(LN(X)) with padding zeroed before each convolution, then "
          "H = Z1 + FFN(LN(Z1)).")


# ----------------------------------------------------------------------------- the receptive field


@torch.no_grad()
def measured_receptive_field(window: int, n_blocks: int, dim: int = 16, seed: int = 0) -> int:
    """How many steps a stack of ``n_blocks`` ConvFormer blocks sees, measured by perturbation:
    perturb input 0 of a long sequence and find the farthest output that moves (over a batch of 8
    random sequences, so a ReLU that happens to be off on one path does not hide the dependency)."""
    torch.manual_seed(seed)
    blocks = [ConvFormerBlock(dim, window).double().eval() for _ in range(n_blocks)]
    K = 2 * n_blocks * window + 4
    x = torch.randn(8, K, dim, dtype=torch.float64)

    def run(z):
        for b in blocks:
            z = b(z)
        return z
    x2 = x.clone()
    x2[:, 0] += torch.randn(8, dim, dtype=torch.float64)
    moved = ((run(x2) - run(x)).abs().amax(dim=(0, 2)) > 1e-12)
    return int(torch.nonzero(moved).max()) + 1


@checker
def check_receptive_field(fn) -> None:
    """Exercise 04: ``fn(window, n_blocks)`` -> steps seen by n stacked ConvFormer blocks.

    The current step counts as one of them."""
    cases = [(2, 1), (3, 2), (6, 1), (4, 3), (6, 2)]
    got = {c: call(fn, *c) for c in cases}
    wrong = [c for c in cases if got[c] != measured_receptive_field(*c)]
    if wrong:
        # the likely mistakes, each a formula; the one that explains every answer is named
        mistakes = [(lambda L, n: 2 * n * (L - 1), "you left out the current step: it counts as one of the "
                                                   "steps seen (the + 1)"),
                    (lambda L, n: n * (L - 1) + 1, "each block holds TWO causal convolutions, and each adds "
                                                   "window - 1 steps of past"),
                    (lambda L, n: 2 * n * L + 1, "a causal convolution with L taps reaches L - 1 steps back "
                                                 "(its last tap is the current step)"),
                    (lambda L, n: 2 * n * L, "a causal convolution with L taps reaches L - 1 steps back "
                                             "(its last tap is the current step)")]
        hint = next((h for f, h in mistakes if all(got[c] == f(*c) for c in cases)),
                    "stack the convolutions: each adds window - 1 steps of past, and a block holds two")
        window, n = wrong[0]
        raise AssertionError(f"for window {window} and {n} block(s) the blocks see "
                             f"{measured_receptive_field(window, n)} steps, your function says {got[wrong[0]]}. "
                             f"Hint: {hint}.")
    print("Correct: every causal convolution adds window - 1 steps of past, and each block has two.")
