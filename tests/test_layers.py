"""layers: the one MLP builder (V(s), c(s), the decoder of Eq. 15, BC, the pre-training heads) and the one dropout."""
import pytest
import torch
from torch import nn

from cgm_lite.agents.registry import build_model
from cgm_lite.config import preset
from cgm_lite.layers import Dropout, dropout_keep_mask, mlp, use_fast_dropout

pytestmark = pytest.mark.usefixtures("one_thread")


def kinds(net):
    return [type(m).__name__ for m in net]


@pytest.mark.parametrize("n_hidden", [0, 1, 3])
def test_structure_for_n_hidden(n_hidden):
    net = mlp(5, 7, n_hidden, 2)
    assert isinstance(net, nn.Sequential)
    assert kinds(net) == ["Linear", "ReLU"] * n_hidden + ["Linear"]
    linears = [m for m in net if isinstance(m, nn.Linear)]
    dims = [(m.in_features, m.out_features) for m in linears]
    assert dims == ([(5, 7)] + [(7, 7)] * (n_hidden - 1) + [(7, 2)] if n_hidden else [(5, 2)])
    assert net(torch.zeros(4, 5)).shape == (4, 2)


def test_dropout_and_tanh_options():
    net = mlp(3, 4, 2, 1, dropout=0.25, tanh=True)
    assert kinds(net) == ["Linear", "ReLU", "Dropout", "Linear", "ReLU", "Dropout", "Linear", "Tanh"]
    assert all(m.p == 0.25 for m in net if isinstance(m, Dropout)) and sum(isinstance(m, Dropout) for m in net) == 2
    assert kinds(mlp(3, 4, 2, 1, dropout=0.0)) == ["Linear", "ReLU", "Linear", "ReLU", "Linear"]
    assert kinds(mlp(3, 4, 1, 1, tanh=True))[-1] == "Tanh"


def test_tanh_output_lies_in_the_action_box():
    torch.manual_seed(0)
    squashed, raw = mlp(4, 16, 2, 3, tanh=True), mlp(4, 16, 2, 3)
    raw.load_state_dict(squashed.state_dict())  # same weights; Tanh has none
    x = 100.0 * torch.randn(256, 4)
    y, z = squashed(x), raw(x)
    assert (y.abs() <= 1).all() and z.abs().max() > 1  # without tanh the outputs leave [-1, 1]
    torch.testing.assert_close(y, torch.tanh(z))


def test_forward_by_hand():
    net = mlp(2, 3, 1, 1)
    with torch.no_grad():
        net[0].weight.copy_(torch.tensor([[1.0, 0.0], [0.0, -1.0], [1.0, 1.0]]))
        net[0].bias.zero_()
        net[2].weight.copy_(torch.tensor([[1.0, 2.0, 3.0]]))
        net[2].bias.fill_(0.5)
    # hidden = relu([1, -2, 3]) = [1, 0, 3]; out = 1 + 0 + 9 + 0.5
    assert net(torch.tensor([[1.0, 2.0]])).item() == pytest.approx(10.5)


# ---- the one dropout (cheap masks on the fast path) ----

@pytest.mark.parametrize("p", [0.1, 0.5, 0.9])
def test_dropout_keep_mask_keeps_one_minus_p(p):
    torch.manual_seed(0)
    keep = dropout_keep_mask((400, 1000), p)
    assert keep.dtype == torch.bool and keep.shape == (400, 1000)
    # 400k Bernoulli draws: the standard error of the rate is <= 0.0008; allow 5 of them
    assert abs(keep.float().mean().item() - (1 - p)) < 0.004
    # the lanes of one 64-bit draw are independent: neighbours agree as often as chance says
    k = keep.flatten().float()
    agree = (k[0::4] * k[1::4]).mean().item()
    assert abs(agree - (1 - p) ** 2) < 0.006


def test_dropout_keep_mask_odd_sizes_and_seeding():
    torch.manual_seed(3)
    a = dropout_keep_mask((7, 3), 0.1)
    torch.manual_seed(3)
    b = dropout_keep_mask((7, 3), 0.1)
    assert a.shape == (7, 3) and torch.equal(a, b)          # seeded by torch's generator
    assert not torch.equal(a, dropout_keep_mask((7, 3), 0.1))  # and it moves on


@pytest.mark.parametrize("fast", [True, False])
def test_dropout_zeroes_about_p_and_scales_the_rest(fast):
    torch.manual_seed(0)
    d = Dropout(0.25, fast=fast).train()
    x = torch.full((200, 1000), 2.0, requires_grad=True)
    y = d(x)
    kept = y != 0
    assert abs(kept.float().mean().item() - 0.75) < 0.005
    assert torch.allclose(y[kept], torch.tensor(2.0 / 0.75))   # inverted dropout: E[y] = x
    y.sum().backward()
    assert torch.allclose(x.grad, kept.float() / 0.75)        # the gradient flows through the kept ones


def test_dropout_is_the_identity_in_eval_mode_and_at_p_zero():
    x = torch.randn(5, 7)
    assert Dropout(0.5).eval()(x) is x
    assert Dropout(0.0).train()(x) is x
    with pytest.raises(ValueError, match=r"dropout p must be in \[0, 1\), got 1.0"):
        Dropout(1.0)


def test_use_fast_dropout_sets_every_dropout_of_a_model():
    cfg = preset("lesson")
    fast = build_model("cgm", cfg, 11, 3)
    plain = build_model("cgm", cfg.override({"model": {"fast": False}}), 11, 3)
    drops = [m for m in fast.modules() if isinstance(m, Dropout)]
    assert len(drops) >= 5 and all(m.fast for m in drops)
    assert all(not m.fast for m in plain.modules() if isinstance(m, Dropout))
    assert not any(isinstance(m, torch.nn.Dropout) for m in fast.modules())  # one dropout in the library
    use_fast_dropout(fast, False)
    assert not any(m.fast for m in drops)
