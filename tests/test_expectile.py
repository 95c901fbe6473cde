"""The shared pieces of V(s) and c(s): StateMLP (and its blobs) and the one fitting loop, fit_expectile."""
import io

import numpy as np
import pytest
import torch
from torch import nn

from cgm_lite.advantage.expectile import StateMLP, expectile, expectile_loss, fit_expectile
from cgm_lite.advantage.predictor import Predictor
from cgm_lite.advantage.value import ValueNet
from cgm_lite.config import PredictorConfig, ValueConfig
from cgm_lite.data.normalizer import ObsNormalizer

pytestmark = pytest.mark.usefixtures("one_thread")


# ----------------------------------------------------------------------------- StateMLP blobs

def fitted_like(cls, seed=0):
    torch.manual_seed(seed)
    norm = ObsNormalizer(np.array([1.0, -2.0, 0.5]), np.array([2.0, 0.5, 1.0]))
    model = cls(norm, hidden=16, n_layers=2, reward_scale=0.25, gamma=0.9)
    with torch.no_grad():  # weights unlike the initialisation a fresh model gets
        for p in model.net.parameters():
            p.add_(torch.randn_like(p))
    return model.eval()


@pytest.mark.parametrize("cls", [StateMLP, ValueNet, Predictor])
def test_blob_round_trip_gives_the_same_predictions(cls):
    model = fitted_like(cls)
    blob = model.to_blob()
    assert blob["kind"] == cls.kind and (blob["obs_dim"], blob["hidden"], blob["n_layers"]) == (3, 16, 2)
    buf = io.BytesIO()
    torch.save(blob, buf)  # plain tensors and numbers: loadable with weights_only=True
    buf.seek(0)
    back = cls.from_blob(torch.load(buf, weights_only=True))
    assert type(back) is cls and not back.training
    obs = np.random.default_rng(0).normal(size=(50, 3)) * 3
    np.testing.assert_array_equal(back.predict(obs), model.predict(obs))
    assert back.reward_scale == 0.25 and back.gamma == pytest.approx(0.9)
    torch.testing.assert_close(back.normalizer.mean, model.normalizer.mean)
    torch.testing.assert_close(back.normalizer.scale, model.normalizer.scale)
    # and a freshly built model of the same shape predicts something else (the weights did travel)
    fresh = cls(ObsNormalizer.identity(3), 16, 2)
    assert not np.allclose(fresh.predict(obs), model.predict(obs))


def test_from_blob_of_the_wrong_kind_raises():
    blob = fitted_like(ValueNet).to_blob()
    with pytest.raises(ValueError, match="my.pt holds a 'value' model, not a 'predictor'"):
        Predictor.from_blob(blob, "my.pt")
    with pytest.raises(ValueError, match="holds a 'predictor' model, not a 'value'"):
        ValueNet.from_blob(fitted_like(Predictor).to_blob())
    with pytest.raises(ValueError, match="blob holds a None model, not a 'state_mlp'"):
        StateMLP.from_blob({"obs_dim": 3})


def test_save_and_load_a_file(tmp_path):
    model = fitted_like(Predictor, seed=1)
    path = model.save(tmp_path / "sub" / "c.pt")
    back = Predictor.load(path)
    obs = np.eye(3)
    np.testing.assert_array_equal(back.predict(obs), model.predict(obs))
    assert back.predict(np.zeros(3)).shape == (1,)  # one observation


# ----------------------------------------------------------------------------- fit_expectile

class Constant(nn.Module):
    """A model with one number: fitting it by expectile regression gives the sample's expectile."""

    def __init__(self):
        super().__init__()
        self.m = nn.Parameter(torch.zeros(()))

    def forward(self, x):
        return self.m.expand(len(x))


Y = torch.tensor([0.0, 1.0, 1.0, 4.0]).repeat(64)  # fixed targets, each row its own value


@pytest.mark.parametrize("sigma, want", [
    (0.5, 1.5),       # the mean
    (0.9, 19 / 6),    # 0.9 (4 - m) = 0.1 (m + 2 (m - 1)) with m in (1, 4): m = 3.8 / 1.2
    (0.1, 0.5),       # 0.1 (2 (1 - m) + (4 - m)) = 0.9 m with m in (0, 1): m = 0.6 / 1.2
])
def test_fit_expectile_reaches_the_hand_computed_expectile(sigma, want):
    assert expectile(Y.numpy(), sigma) == pytest.approx(want, abs=1e-12)  # the exact solver agrees
    model = Constant()
    trace = []
    cfg = PredictorConfig(steps=800, batch_size=512, lr=2e-2, weight_decay=0.0)
    losses = fit_expectile(model, torch.zeros(len(Y), 1), lambda idx: Y[idx], sigma, cfg, seed=0,
                           after_step=lambda: trace.append(model.m.item()), progress=False)
    assert losses.shape == (800,) and losses.dtype == np.float64 and len(trace) == 800
    assert np.mean(trace[-400:]) == pytest.approx(want, abs=0.05)
    assert losses[-100:].mean() < losses[:10].mean()


def test_fit_expectile_batches_come_from_the_seeded_generator():
    model = Constant()
    seen = []

    def targets(idx):
        seen.append(idx.numpy().copy())
        return Y[idx]
    cfg = ValueConfig(steps=3, batch_size=8, lr=1e-3, weight_decay=0.0)
    losses = fit_expectile(model, torch.zeros(len(Y), 1), targets, 0.7, cfg, seed=5, progress=False)
    rng = np.random.default_rng(5)
    for idx in seen:
        np.testing.assert_array_equal(idx, rng.integers(0, len(Y), 8))
    # the first loss is the batch's loss at the starting point (m = 0), before the update
    first = expectile_loss(Y[seen[0]].numpy().astype(np.float64), 0.7).mean()
    assert losses[0] == pytest.approx(first, rel=1e-6)
    assert model.m.item() > 0  # the update moved m towards the targets


def test_fit_expectile_is_deterministic_under_a_seed():
    def run(seed):
        torch.manual_seed(0)
        model = nn.Sequential(nn.Linear(2, 8), nn.ReLU(), nn.Linear(8, 1), nn.Flatten(0))
        x = torch.from_numpy(np.random.default_rng(1).normal(size=(200, 2)).astype(np.float32))
        y = x[:, 0] * 2 + x[:, 1] ** 2
        cfg = PredictorConfig(steps=40, batch_size=32, lr=1e-2)
        return fit_expectile(model, x, lambda idx: y[idx], 0.8, cfg, seed=seed, progress=False), model
    (a, ma), (b, mb), (c, _) = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    for pa, pb in zip(ma.parameters(), mb.parameters()):
        assert torch.equal(pa, pb)
