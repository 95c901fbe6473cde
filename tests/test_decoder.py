import numpy as np
import pytest
import torch

from cgm_lite.mdi.decoder import AdvantageDecoder
from cgm_lite.mdi.dual_attention import sinusoidal_positions


pytestmark = pytest.mark.usefixtures("float64")


@pytest.mark.parametrize("head", ["mlp", "transformer"])
def test_decoder_shapes_range_and_causality(head):
    torch.manual_seed(0)
    K, d = 8, 16
    dec = AdvantageDecoder(d, act_dim=3, window=3, dropout=0.1, head=head).eval()
    cond, hs = torch.randn(2, K, 1), torch.randn(2, K, d)
    y0 = dec(cond, hs)
    assert y0.shape == (2, K, 3)
    assert (y0.abs() <= 1).all()
    assert torch.equal(dec(cond.squeeze(-1), hs), y0)      # (B, K) advantages accepted
    for t in range(K):
        for which in ("cond", "hs"):
            c2, h2 = cond.clone(), hs.clone()
            x = c2 if which == "cond" else h2
            x[:, t] += torch.randn_like(x[:, t])
            changed = (dec(c2, h2) - y0).abs().amax(dim=(0, 2)) > 1e-12
            assert not changed[:t].any(), f"{which} at {t} reached an earlier action"
            assert changed[t]


def test_eq_14_15_by_hand():
    torch.manual_seed(1)
    K, d = 5, 8
    dec = AdvantageDecoder(d, act_dim=2, window=2).eval()
    cond, hs = torch.randn(1, K, 1), torch.randn(1, K, d)
    ae_bar = dec.embed(cond) + sinusoidal_positions(torch.arange(K), d)          # Eq. 14
    h = dec.ln(ae_bar)
    for conv in dec.conv.convs:
        w = conv.weight[:, 0, :]                                                  # (C, 2): [past, now]
        prev = torch.cat([torch.zeros(1, 1, d), h[:, :-1]], dim=1)
        h = torch.relu(prev * w[:, 0] + h * w[:, 1] + conv.bias)
    ae_hat = ae_bar + h
    expected = dec.mlp(torch.cat([ae_hat, hs], dim=-1))                           # Eq. 15
    np.testing.assert_allclose(dec(cond, hs).detach().numpy(), expected.detach().numpy(), atol=1e-12)


def test_padding_is_ignored_and_bad_head():
    torch.manual_seed(2)
    dec = AdvantageDecoder(8, act_dim=2, window=3, head="transformer").eval()
    cond, hs = torch.randn(2, 6, 1), torch.randn(2, 6, 8)
    mask = torch.ones(2, 6, dtype=torch.bool)
    mask[:, :2] = False
    c2, h2 = cond.clone(), hs.clone()
    c2[:, :2], h2[:, :2] = 7.0, -7.0
    np.testing.assert_allclose(dec(cond, hs, mask)[:, 2:].detach().numpy(),
                               dec(c2, h2, mask)[:, 2:].detach().numpy(), atol=1e-10)
    with pytest.raises(ValueError, match="head"):
        AdvantageDecoder(8, 2, head="lstm")
