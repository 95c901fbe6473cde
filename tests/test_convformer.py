import numpy as np
import pytest
import torch

from cgm_lite.mdi.convformer import (ConvBlock, ConvFormerBlock, ConvModule, FeedForward, causal_conv1d,
                                     causal_conv_matrix, depthwise_causal_conv, receptive_field)


pytestmark = pytest.mark.usefixtures("float64")


def influence(f, x, t, *args):
    """Bool (K,): which output steps change when input step t is perturbed."""
    base = f(x, *args)
    x2 = x.clone()
    x2[:, t] += torch.randn_like(x2[:, t])
    return (f(x2, *args) - base).abs().amax(dim=(0, 2)) > 1e-12


def test_causal_conv1d_known_values():
    x = torch.arange(1.0, 6.0).reshape(1, 5, 1)          # 1, 2, 3, 4, 5
    w = torch.tensor([[[1.0, 2.0, 3.0]]])                # w_0 = 1 (oldest) ... w_2 = 3 (current)
    y = causal_conv1d(x, w).flatten()
    # y_i = 1 x_{i-2} + 2 x_{i-1} + 3 x_i, zeros before the start
    np.testing.assert_allclose(y.numpy(), [3, 2 + 6, 1 + 4 + 9, 2 + 6 + 12, 3 + 8 + 15])


def test_depthwise_matrix_equals_convolution():
    torch.manual_seed(0)
    x, w, b = torch.randn(3, 9, 4), torch.randn(4, 1, 5), torch.randn(4)
    np.testing.assert_allclose(depthwise_causal_conv(x, w, b).numpy(),
                               causal_conv1d(x, w, b, groups=4).numpy(), atol=1e-12)
    m = causal_conv_matrix(w, 9)
    assert m.shape == (4, 9, 9)
    assert torch.all(m.triu(1) == 0)                                # causal
    assert torch.all(m.tril(-5) == 0)                               # 5 taps only
    assert torch.all(torch.diagonal(m, dim1=1, dim2=2) == w[:, :, -1])  # the current step's tap


def test_receptive_field_formula_and_bad_input():
    assert receptive_field(6) == 11 and receptive_field(3, 1) == 3 and receptive_field(1, 4) == 1
    with pytest.raises(ValueError, match="window"):
        receptive_field(0)
    with pytest.raises(ValueError, match="x must be"):
        causal_conv1d(torch.zeros(4, 3), torch.zeros(3, 1, 2))


@pytest.mark.parametrize("depthwise", [True, False])
def test_conv_block_is_causal_with_receptive_field_2L_minus_1(depthwise):
    torch.manual_seed(1)
    L, K = 3, 12
    block = ConvBlock(8, L, depthwise)
    x = torch.randn(2, K, 8)
    for t in range(K):
        changed = influence(block, x, t)
        assert not changed[:t].any(), f"input {t} reached an earlier output"
        assert changed[t], "the current step must matter"
        reach = torch.nonzero(changed).max().item()
        assert reach <= t + receptive_field(L) - 1
    # the farthest output an input reaches is exactly 2L-2 steps later
    assert influence(block, x, 0)[receptive_field(L) - 1]


def test_convformer_block_matches_eq_9_10_by_hand():
    torch.manual_seed(2)
    blk = ConvFormerBlock(6, window=4, dropout=0.0).eval()
    x = torch.randn(2, 7, 6)
    h = blk.ln1(x)
    for conv in blk.conv.convs:  # two causal depthwise convolutions, each + ReLU (Eq. 9)
        w = conv.weight[:, 0, :]  # (C, L)
        pad = torch.cat([torch.zeros(2, 3, 6), h], dim=1)
        h = torch.relu(torch.stack([(pad[:, i:i + 4] * w.T).sum(1) for i in range(7)], 1) + conv.bias)
    z1 = x + h
    ffn = blk.ffn.net
    expected = z1 + ffn[2](torch.nn.functional.gelu(ffn[0](blk.ln2(z1))))  # Eq. 10
    np.testing.assert_allclose(blk(x).detach().numpy(), expected.detach().numpy(), atol=1e-12)


@pytest.mark.parametrize("make", [lambda: ConvFormerBlock(8, 3, dropout=0.1),
                                  lambda: ConvFormerBlock(8, 3, depthwise=False),
                                  lambda: ConvModule(8, 3)])
def test_blocks_causal_and_padding_free(make):
    torch.manual_seed(3)
    blk = make().eval()
    x = torch.randn(2, 10, 8)
    for t in range(10):
        assert not influence(blk, x, t)[:t].any()
    # left padding: the content of padded slots never reaches a real token ...
    mask = torch.ones(2, 10, dtype=torch.bool)
    mask[:, :4] = False
    x2 = x.clone()
    x2[:, :4] = 100 * torch.randn(2, 4, 8)
    np.testing.assert_allclose(blk(x, mask)[:, 4:].detach().numpy(), blk(x2, mask)[:, 4:].detach().numpy(),
                               atol=1e-10)
    # ... and a padded window gives the outputs of the same window without padding
    np.testing.assert_allclose(blk(x, mask)[:, 4:].detach().numpy(), blk(x[:, 4:]).detach().numpy(),
                               atol=1e-10)


def test_shapes_and_determinism():
    torch.manual_seed(4)
    a = ConvFormerBlock(16, 6, dropout=0.1)
    torch.manual_seed(4)
    b = ConvFormerBlock(16, 6, dropout=0.1)
    x = torch.randn(3, 20, 16)
    torch.manual_seed(5)
    ya = a(x)                       # training mode: dropout active, seeded
    torch.manual_seed(5)
    yb = b(x)
    assert ya.shape == (3, 20, 16)
    assert torch.equal(ya, yb)
    assert FeedForward(16)(x).shape == x.shape
