"""MDIConfig.fast: the CPU speed paths give the numbers of the plain equations (float64, eval mode).

The speed paths: the depthwise convolution as a batched matmul (ConvBlock), the built-in causal mask
when there is no padding and the state queries alone in the last dual block (DualTransformerBlock),
and skipping the action stream where nothing reads it (ablation (e)). Each is compared with a copy of
the same weights built with ``fast=False``: outputs, with and without a padding mask, and gradients.
"""

import numpy as np
import pytest
import torch

from cgm_lite.config import MDIConfig
from cgm_lite.mdi.cgm import CGM
from cgm_lite.mdi.convformer import ConvBlock, ConvFormerBlock, ConvModule
from cgm_lite.mdi.decoder import AdvantageDecoder
from cgm_lite.mdi.dual_attention import DualTransformerBlock
from cgm_lite.mdi.windows import WindowBatch

pytestmark = pytest.mark.usefixtures("float64", "one_thread")

OBS, ACT, K, B = 5, 2, 8, 3
VARIANTS = [None, "a", "b", "c", "d", "e", "f"]


def pair(make_fast, make_plain):
    """A fast module and a plain one holding the same weights."""
    torch.manual_seed(0)
    fast = make_fast().eval()
    plain = make_plain().eval()
    plain.load_state_dict(fast.state_dict())
    return fast, plain


def padding_mask():
    mask = torch.ones(B, K, dtype=torch.bool)
    mask[0, :5] = False
    mask[1, :1] = False
    return mask


def assert_same_grads(a: torch.nn.Module, b: torch.nn.Module):
    ga, gb = dict(a.named_parameters()), dict(b.named_parameters())
    assert ga.keys() == gb.keys()
    n_compared = 0
    for name in ga:
        x, y = ga[name].grad, gb[name].grad
        if x is None or y is None:  # nothing the output reads: must be so on both paths
            zero = lambda g: g is None or not g.abs().any()  # noqa: E731
            assert zero(x) and zero(y), f"{name}: gradient on one path only"
            continue
        np.testing.assert_allclose(x.numpy(), y.numpy(), rtol=1e-9, atol=1e-11, err_msg=name)
        n_compared += 1
    assert n_compared > 0


def cgm_pair(ablation):
    cfg = MDIConfig(obs_dim=OBS, act_dim=ACT, embed_dim=16, n_layers=2, n_heads=2, context=K,
                    conv_window=3, ablation=ablation)
    fast, plain = pair(lambda: CGM(cfg), lambda: CGM(cfg.sized(OBS, ACT, fast=False)))
    assert fast.cfg.fast and not plain.cfg.fast
    return fast, plain


def cgm_inputs(seed=0):
    g = torch.Generator().manual_seed(seed)
    return dict(states=torch.randn(B, K, OBS, generator=g),
                actions=torch.rand(B, K, ACT, generator=g) * 2 - 1,
                cond=torch.randn(B, K, generator=g), timesteps=torch.arange(K).repeat(B, 1) + 2)


@pytest.mark.parametrize("ablation", VARIANTS)
@pytest.mark.parametrize("masked", [False, True])
def test_cgm_fast_equals_plain_outputs_and_gradients(ablation, masked):
    fast, plain = cgm_pair(ablation)
    x = cgm_inputs()
    mask = padding_mask() if masked else None
    y_fast, y_plain = fast(**x, mask=mask), plain(**x, mask=mask)
    assert y_fast.dtype == torch.float64 and y_fast.shape == (B, K, ACT)
    np.testing.assert_allclose(y_fast.detach().numpy(), y_plain.detach().numpy(), rtol=1e-10, atol=1e-12)
    # gradients of Eq. 16 over the real tokens (padding masked) or of a random projection of every output
    if masked:
        batch = WindowBatch(states=x["states"], actions=x["actions"], cond=x["cond"], mask=mask,
                            timesteps=x["timesteps"], index=torch.zeros(B, K, dtype=torch.long))
        fast.loss(batch).backward()
        plain.loss(batch).backward()
    else:
        w = torch.randn(B, K, ACT, generator=torch.Generator().manual_seed(1))
        (y_fast * w).sum().backward()
        (plain(**x) * w).sum().backward()
    assert_same_grads(fast, plain)


@pytest.mark.parametrize("ablation", VARIANTS)
def test_cgm_encoder_streams_agree_when_both_are_asked_for(ablation):
    # need_actions=True (pre-training reads H_bar^A): both streams equal on the two paths
    fast, plain = cgm_pair(ablation)
    x = cgm_inputs(seed=2)
    mask = padding_mask()
    for m in (None, mask):
        hs_f, ha_f = fast.encode(x["states"], x["actions"], m, x["timesteps"])
        hs_p, ha_p = plain.encode(x["states"], x["actions"], m, x["timesteps"])
        np.testing.assert_allclose(hs_f.detach().numpy(), hs_p.detach().numpy(), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(ha_f.detach().numpy(), ha_p.detach().numpy(), rtol=1e-10, atol=1e-12)
    # need_actions=False: the fast path drops H_bar^A, the state stream is unchanged
    hs_only, none = fast.encode(x["states"], x["actions"], mask, x["timesteps"], need_actions=False)
    hs_p, _ = plain.encode(x["states"], x["actions"], mask, x["timesteps"], need_actions=False)
    assert none is None
    np.testing.assert_allclose(hs_only.detach().numpy(), hs_p.detach().numpy(), rtol=1e-10, atol=1e-12)


# ----------------------------------------------------------------------------- the dual block alone

@pytest.mark.parametrize("masked", [False, True])
@pytest.mark.parametrize("with_positions", [False, True])
def test_dual_block_state_queries_alone_give_the_same_h_bar_s(masked, with_positions):
    d, N = 8, 6
    fast, plain = pair(lambda: DualTransformerBlock(d, n_heads=2, dropout=0.1, fast=True),
                       lambda: DualTransformerBlock(d, n_heads=2, dropout=0.1, fast=False))
    g = torch.Generator().manual_seed(3)
    hs, ha = torch.randn(B, N, d, generator=g), torch.randn(B, N, d, generator=g)
    mask = padding_mask()[:, :N] if masked else None
    pos = torch.arange(N) + 4 if with_positions else None
    s_all, a_all = fast(hs, ha, mask, pos, need_actions=True)
    s_only, _ = fast(hs, ha, mask, pos, need_actions=False)  # (what it returns for H_bar^A: see
    # tests/test_dual_attention.py::test_state_only_mode_returns_none_for_the_action_stream)
    s_plain, a_plain = plain(hs, ha, mask, pos, need_actions=False)  # the plain path always does both
    assert a_plain is not None
    for s in (s_only, s_plain):
        np.testing.assert_allclose(s.detach().numpy(), s_all.detach().numpy(), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a_all.detach().numpy(), a_plain.detach().numpy(), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("masked", [False, True])
def test_dual_block_fast_equals_plain_gradients(masked):
    d, N = 8, 5
    fast, plain = pair(lambda: DualTransformerBlock(d, fast=True),
                       lambda: DualTransformerBlock(d, fast=False))
    g = torch.Generator().manual_seed(4)
    hs, ha = torch.randn(B, N, d, generator=g), torch.randn(B, N, d, generator=g)
    ws, wa = torch.randn(B, N, d, generator=g), torch.randn(B, N, d, generator=g)
    mask = padding_mask()[:, :N] if masked else None
    for blk in (fast, plain):
        s, a = blk(hs, ha, mask, torch.arange(N))
        ((s * ws).sum() + (a * wa).sum()).backward()
    assert_same_grads(fast, plain)


# ----------------------------------------------------------------------------- the convolutions

@pytest.mark.parametrize("masked", [False, True])
@pytest.mark.parametrize("window", [1, 3, 6])
def test_conv_block_fast_equals_plain(masked, window):
    fast, plain = pair(lambda: ConvBlock(8, window, depthwise=True, fast=True),
                       lambda: ConvBlock(8, window, depthwise=True, fast=False))
    assert fast.fast and not plain.fast
    x = torch.randn(B, K, 8, generator=torch.Generator().manual_seed(5), requires_grad=True)
    mask = padding_mask() if masked else None
    y_fast, y_plain = fast(x, mask), plain(x, mask)
    np.testing.assert_allclose(y_fast.detach().numpy(), y_plain.detach().numpy(), rtol=1e-10, atol=1e-12)
    w = torch.randn(B, K, 8, generator=torch.Generator().manual_seed(6))
    gx_fast, = torch.autograd.grad((y_fast * w).sum(), x)
    gx_plain, = torch.autograd.grad((y_plain * w).sum(), x)
    np.testing.assert_allclose(gx_fast.numpy(), gx_plain.numpy(), rtol=1e-10, atol=1e-12)
    (fast(x, mask) * w).sum().backward()
    (plain(x, mask) * w).sum().backward()
    assert_same_grads(fast, plain)


def test_fast_applies_to_depthwise_convolutions_only():
    assert not ConvBlock(8, 3, depthwise=False, fast=True).fast  # a full Conv1d has no matmul form here
    assert not ConvBlock(1, 3, depthwise=True, fast=True).fast
    # the blocks and the decoder pass the switch down
    assert ConvFormerBlock(8, 3, fast=True).conv.fast and not ConvFormerBlock(8, 3, fast=False).conv.fast
    assert ConvModule(8, 3, fast=True).conv.fast and not ConvModule(8, 3, fast=False).conv.fast
    assert not AdvantageDecoder(8, 2, fast=False).conv.fast
    plain = CGM(MDIConfig(obs_dim=OBS, act_dim=ACT, embed_dim=8, n_layers=1, context=K, fast=False))
    assert not any(getattr(m, "fast", False) for m in plain.modules())
