"""layers.mlp: the one MLP builder (V(s), c(s), the decoder of Eq. 15, BC, the pre-training heads)."""
import pytest
import torch
from torch import nn

from cgm_lite.layers import mlp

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
    assert all(m.p == 0.25 for m in net if isinstance(m, nn.Dropout))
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
