import math

import numpy as np
import pytest
import torch

from cgm_lite.mdi.dual_attention import (CausalSelfAttentionBlock, DualTransformerBlock, causal_keys,
                                         deinterleave, dual_attention_rule, interleave,
                                         multihead_attention, sinusoidal_positions)


pytestmark = pytest.mark.usefixtures("float64")


def test_sinusoid_known_values():
    pe = sinusoidal_positions(torch.tensor([0, 1, 5]), 4, base=10000.0)
    assert pe.shape == (3, 4)
    np.testing.assert_allclose(pe[0].numpy(), [0, 1, 0, 1], atol=1e-7)           # sin 0, cos 0
    np.testing.assert_allclose(pe[1].numpy(), [math.sin(1), math.cos(1), math.sin(0.01), math.cos(0.01)],
                               atol=1e-6)                                             # 10000^(2/4) = 100
    lit = sinusoidal_positions(torch.tensor([5]), 4, base=1000.0)                  # Eq. 11 as printed
    np.testing.assert_allclose(lit[0, 2].item(), math.sin(5 / math.sqrt(1000)), atol=1e-6)
    assert sinusoidal_positions(torch.zeros(2, 7, dtype=torch.long), 8).shape == (2, 7, 8)
    with pytest.raises(ValueError, match="even"):
        sinusoidal_positions(torch.arange(3), 5)


def test_interleave_order_and_inverse():
    hs = torch.tensor([[[1.0], [2.0]]])
    ha = torch.tensor([[[10.0], [20.0]]])
    h = interleave(hs, ha)
    assert h.flatten().tolist() == [1.0, 10.0, 2.0, 20.0]                             # s1 a1 s2 a2
    s, a = deinterleave(h)
    assert torch.equal(s, hs) and torch.equal(a, ha)
    with pytest.raises(ValueError, match="same shape"):
        interleave(hs, ha[:, :1])


def test_dual_rule_known_table():
    s, a = dual_attention_rule(2)      # keys: s1 a1 s2 a2
    assert s.tolist() == [[True, False, False, False], [True, True, True, False]]
    assert a.tolist() == [[True, True, False, False], [True, True, True, True]]


def test_allowed_keys_padding_rows_never_empty():
    mask = torch.tensor([[False, False, True, True]])
    allowed = causal_keys(4, mask)
    assert allowed.shape == (1, 1, 4, 4)
    assert allowed.any(-1).all()                      # every query has a key
    assert not allowed[0, 0, 2:, :2].any()            # real queries never see padding
    assert causal_keys(4, None, causal=False) is None


def _streams(block, hs, ha, mask=None, **kw):
    s, a = block(hs, ha, mask, **kw)
    return s, a


def test_dual_block_causal_rule_by_perturbation():
    torch.manual_seed(0)
    K, d = 6, 8
    blk = DualTransformerBlock(d, n_heads=2, dropout=0.1).eval()
    hs, ha = torch.randn(2, K, d), torch.randn(2, K, d)
    pos = torch.arange(K)
    s0, a0 = blk(hs, ha, positions=pos)
    for t in range(K):
        for which in ("s", "a"):
            hs2, ha2 = hs.clone(), ha.clone()
            (hs2 if which == "s" else ha2)[:, t] += torch.randn(2, d)
            s1, a1 = blk(hs2, ha2, positions=pos)
            ds = (s1 - s0).abs().amax(dim=(0, 2)) > 1e-12
            da = (a1 - a0).abs().amax(dim=(0, 2)) > 1e-12
            if which == "s":   # s_t reaches state and action outputs at >= t
                assert not ds[:t].any() and not da[:t].any() and ds[t] and da[t]
            else:              # a_t reaches action outputs at >= t, state outputs only at > t
                assert not ds[:t + 1].any() and not da[:t].any() and da[t]
                if t + 1 < K:
                    assert ds[t + 1]


def test_dual_block_equals_two_separate_cross_attentions():
    """The interleaved single call equals Eq. 13 computed as two masked cross-attentions."""
    torch.manual_seed(1)
    K, d, H = 5, 8, 2
    blk = DualTransformerBlock(d, n_heads=H).eval()
    hs, ha = torch.randn(3, K, d), torch.randn(3, K, d)
    ns, na = blk.ln_s(hs), blk.ln_a(ha)
    hbar = interleave(ns, na)
    k, v = blk.kv(hbar).chunk(2, dim=-1)
    rule_s, rule_a = dual_attention_rule(K)
    xs, _ = multihead_attention(blk.q_s(ns), k, v, H, rule_s)
    xa, _ = multihead_attention(blk.q_a(na), k, v, H, rule_a)
    s = hs + blk.out_s(xs)
    a = ha + blk.out_a(xa)
    s = s + blk.ffn_s(blk.ln2_s(s))
    a = a + blk.ffn_a(blk.ln2_a(a))
    s_blk, a_blk = blk(hs, ha)
    np.testing.assert_allclose(s_blk.detach().numpy(), s.detach().numpy(), atol=1e-12)
    np.testing.assert_allclose(a_blk.detach().numpy(), a.detach().numpy(), atol=1e-12)


def test_state_only_mode_equals_full_block():
    torch.manual_seed(5)
    blk = DualTransformerBlock(8, n_heads=2).eval()
    hs, ha = torch.randn(2, 5, 8), torch.randn(2, 5, 8)
    mask = torch.ones(2, 5, dtype=torch.bool)
    mask[1, :2] = False
    for m in (None, mask):
        s_full, _ = blk(hs, ha, m, torch.arange(5))
        s_only, _ = blk(hs, ha, m, torch.arange(5), need_actions=False)
        np.testing.assert_allclose(s_only.detach().numpy(), s_full.detach().numpy(), atol=1e-12)


def test_state_only_mode_returns_none_for_the_action_stream():
    torch.manual_seed(5)
    blk = DualTransformerBlock(8, n_heads=2).eval()
    hs, ha = torch.randn(2, 5, 8), torch.randn(2, 5, 8)
    _, a_none = blk(hs, ha, None, torch.arange(5), need_actions=False)
    assert a_none is None


def test_attention_maps_rows_and_zeros():
    torch.manual_seed(2)
    blk = DualTransformerBlock(8, n_heads=2).eval()
    w = blk.attention_maps(torch.randn(2, 4, 8), torch.randn(2, 4, 8))
    assert w.shape == (2, 2, 8, 8)
    np.testing.assert_allclose(w.sum(-1).detach().numpy(), 1.0, atol=1e-12)
    assert torch.all(w.detach().triu(1) == 0)


def test_dual_block_padding_and_bidirectional_switch():
    torch.manual_seed(3)
    K, d = 6, 8
    blk = DualTransformerBlock(d).eval()
    hs, ha = torch.randn(2, K, d), torch.randn(2, K, d)
    mask = torch.ones(2, K, dtype=torch.bool)
    mask[0, :3] = False
    pos = torch.arange(K).expand(2, K)
    s0, a0 = blk(hs, ha, mask, pos)
    assert torch.isfinite(s0).all() and torch.isfinite(a0).all()
    hs2, ha2 = hs.clone(), ha.clone()
    hs2[0, :3], ha2[0, :3] = 50.0, -50.0
    s1, a1 = blk(hs2, ha2, mask, pos)
    np.testing.assert_allclose(s1[mask].detach().numpy(), s0[mask].detach().numpy(), atol=1e-10)
    np.testing.assert_allclose(a1[mask].detach().numpy(), a0[mask].detach().numpy(), atol=1e-10)
    # padded window == the same window unpadded, with the same positions
    s_short, _ = blk(hs[:1, 3:], ha[:1, 3:], None, pos[:1, 3:])
    np.testing.assert_allclose(s0[0, 3:].detach().numpy(), s_short[0].detach().numpy(), atol=1e-10)
    # causal=False really lets the future in (used by masked hindsight control)
    ha3 = ha.clone()
    ha3[:, -1] += torch.randn(2, d)  # (a constant shift would vanish in the LayerNorm)
    s_bi0, _ = blk(hs, ha, causal=False)
    s_bi1, _ = blk(hs, ha3, causal=False)
    assert (s_bi1[:, 0] - s_bi0[:, 0]).abs().max() > 1e-6


def test_causal_self_attention_block():
    torch.manual_seed(4)
    blk = CausalSelfAttentionBlock(8, n_heads=2, dropout=0.1).eval()
    x = torch.randn(2, 7, 8)
    y0 = blk(x)
    assert y0.shape == x.shape
    for t in range(7):
        x2 = x.clone()
        x2[:, t] += torch.randn(2, 8)
        changed = (blk(x2) - y0).abs().amax(dim=(0, 2)) > 1e-12
        assert not changed[:t].any() and changed[t]
    mask = torch.ones(2, 7, dtype=torch.bool)
    mask[:, :2] = False
    x3 = x.clone()
    x3[:, :2] = 9.0
    np.testing.assert_allclose(blk(x3, mask)[:, 2:].detach().numpy(), blk(x, mask)[:, 2:].detach().numpy(),
                               atol=1e-10)
    with pytest.raises(ValueError, match="divisible"):
        CausalSelfAttentionBlock(6, n_heads=4)
    with pytest.raises(ValueError, match="divisible"):
        DualTransformerBlock(6, n_heads=4)
