"""The one observation normaliser: numpy and torch agree, hand-computed z-scores, and it is a proper
nn.Module (its ``transform`` no longer overrides nn.Module.apply)."""
import numpy as np
import pytest
import torch

from cgm_lite.advantage.value import ValueNet
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.normalizer import ObsNormalizer

pytestmark = pytest.mark.usefixtures("one_thread")


def dataset(obs):
    n = len(obs)
    return OfflineDataset(observations=obs, actions=np.zeros((n, 1)), rewards=np.zeros(n),
                          next_observations=obs, terminals=np.zeros(n, bool), timeouts=np.zeros(n, bool))


def test_transform_numpy_equals_forward_torch():
    rng = np.random.default_rng(0)
    obs = (rng.normal(size=(300, 4)) * [1, 5, 0.1, 30] + [0, -3, 2, 100]).astype(np.float32)
    norm = ObsNormalizer.from_dataset(dataset(obs))
    z_np = norm.transform(obs)
    z_t = norm(torch.from_numpy(obs))
    assert isinstance(z_np, np.ndarray) and z_np.dtype == np.float32 and isinstance(z_t, torch.Tensor)
    np.testing.assert_allclose(z_np, z_t.numpy(), rtol=1e-6, atol=1e-6)
    # any leading shape (windows (B, K, obs_dim), a single observation (obs_dim,))
    w = obs[:24].reshape(2, 3, 4, 4)
    np.testing.assert_allclose(norm.transform(w), norm(torch.from_numpy(w)).numpy(), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(norm.transform(obs[0]), z_np[0], rtol=1e-6)


def test_hand_computed_z_scores():
    obs = np.array([[1.0, 10.0], [3.0, 10.0], [5.0, 10.0]], np.float32)
    norm = ObsNormalizer.from_dataset(dataset(obs))
    std0 = np.sqrt(((np.array([1, 3, 5]) - 3.0) ** 2).mean())  # population std, 1.633
    np.testing.assert_allclose(norm.mean.numpy(), [3.0, 10.0])
    np.testing.assert_allclose(norm.scale.numpy(), [std0 + 1e-3, 1e-3], rtol=1e-6)  # ACT's eps = 1e-3
    z = norm.transform(np.array([[5.0, 10.5]]))
    np.testing.assert_allclose(z, [[2.0 / (std0 + 1e-3), 0.5 / 1e-3]], rtol=1e-5)
    explicit = ObsNormalizer([1.0, -1.0], [2.0, 0.5], eps=0.0)
    np.testing.assert_allclose(explicit.transform([[3.0, 0.0]]), [[1.0, 2.0]])
    np.testing.assert_allclose(explicit(torch.tensor([[3.0, 0.0]])).numpy(), [[1.0, 2.0]])


def test_identity_and_bad_input():
    ident = ObsNormalizer.identity(3)
    x = np.array([[1.5, -2.0, 7.0]], np.float32)
    np.testing.assert_array_equal(ident.transform(x), x)
    assert ident.obs_dim == 3
    with pytest.raises(ValueError, match="observations have 2 features, the normaliser expects 3"):
        ident.transform(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="observations have 2 features, the normaliser expects 3"):
        ident(torch.zeros(4, 2))
    with pytest.raises(ValueError, match="mean and std must be 1-D of equal size"):
        ObsNormalizer(np.zeros(3), np.ones(2))


def test_statistics_are_buffers_saved_with_a_model():
    norm = ObsNormalizer([1.0, 2.0], [3.0, 4.0])
    assert set(norm.state_dict()) == {"mean", "scale"} and list(norm.parameters()) == []
    back = ObsNormalizer.identity(2)
    back.load_state_dict(norm.state_dict())
    np.testing.assert_array_equal(back.transform([[0.0, 0.0]]), norm.transform([[0.0, 0.0]]))


def test_nn_module_apply_reaches_every_submodule():
    # ObsNormalizer used to define .apply(numpy), which broke nn.Module.apply on every model holding one
    net = ValueNet(ObsNormalizer.identity(3), hidden=8, n_layers=2)
    seen = []

    def init_fn(m):
        seen.append(type(m).__name__)
        if isinstance(m, torch.nn.Linear):
            torch.nn.init.constant_(m.weight, 0.5)
            torch.nn.init.zeros_(m.bias)
    assert net.apply(init_fn) is net
    assert seen.count("Linear") == 3 and "ObsNormalizer" in seen and seen[-1] == "ValueNet"
    # every layer 0.5, biases 0, ReLU: each hidden unit is 0.5 * sum of the inputs, and so on
    x = np.array([[1.0, 2.0, 3.0]])
    assert net.predict(x)[0] == pytest.approx(0.5 * 8 * 0.5 * 8 * 0.5 * 6.0)
