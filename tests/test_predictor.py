"""The predictor c(s) of Eq. 7 and its exact binned version."""
import numpy as np
import pytest
import torch

from cgm_lite.advantage import predictor as P
from cgm_lite.advantage.expectile import expectile
from cgm_lite.advantage.gae import AEDataset, relabel
from cgm_lite.config import GAEConfig, PredictorConfig, preset
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.normalizer import ObsNormalizer


pytestmark = pytest.mark.usefixtures("one_thread")


def two_state_ae(n=800, seed=0):
    """States 0 and 1 (one-hot); the AE labels at state k are spread around k with a known max."""
    rng = np.random.default_rng(seed)
    k = np.arange(n) % 2
    obs = np.eye(2, dtype=np.float32)[k]
    ds = OfflineDataset(observations=obs, actions=np.zeros((n, 1)), rewards=np.zeros(n),
                        next_observations=obs, terminals=np.ones(n, bool), timeouts=np.zeros(n, bool))
    adv = (k + rng.choice([-1.0, 0.0, 1.0], size=n)).astype(np.float32)
    return AEDataset(dataset=ds, advantages=adv, raw_advantages=adv.astype(float), values=np.zeros(n),
                     gamma=0.99, lam=0.0, reward_scale=1.0, normalize="none", adv_factor=1.0), k


SMALL = dict(hidden=32, n_layers=2, batch_size=512, lr=1e-3, weight_decay=0.0)


def small(sigma2, **kw) -> PredictorConfig:
    return PredictorConfig(**(SMALL | dict(sigma2=sigma2) | kw))


@pytest.mark.parametrize("sigma2", [0.5, 0.9])
def test_fit_predictor_learns_the_expectile_per_state(sigma2):
    d_ae, k = two_state_ae()
    fit = P.fit_predictor(d_ae, small(sigma2, steps=1000), progress=False)
    got = fit.model.predict(np.eye(2))
    want = [expectile(d_ae.advantages[k == s], sigma2) for s in (0, 1)]
    np.testing.assert_allclose(got, want, atol=0.1)
    assert fit.losses.shape == (1000,)


def test_high_sigma2_goes_towards_the_maximum():
    d_ae, k = two_state_ae()
    lo = P.fit_predictor(d_ae, small(0.5, steps=600), progress=False).model.predict(np.eye(2))
    hi = P.fit_predictor(d_ae, small(0.98, steps=600), progress=False).model.predict(np.eye(2))
    assert np.all(hi > lo + 0.5)
    assert np.all(hi <= np.array([1.0, 2.0]) + 0.1)  # never far beyond the in-sample maximum


def test_fit_predictor_deterministic_and_saves(tmp_path):
    d_ae, _ = two_state_ae(200)
    a = P.fit_predictor(d_ae, small(0.98, steps=30), seed=1, progress=False)
    b = P.fit_predictor(d_ae, small(0.98, steps=30), seed=1, progress=False)
    c = P.fit_predictor(d_ae, small(0.98, steps=30), seed=2, progress=False)
    np.testing.assert_array_equal(a.losses, b.losses)
    assert not np.array_equal(a.losses, c.losses)
    back = P.Predictor.load(a.model.save(tmp_path / "c.pt"))
    np.testing.assert_array_equal(back.predict(np.eye(2)), a.model.predict(np.eye(2)))


def test_fit_predictor_uses_a_given_normalizer():
    d_ae, _ = two_state_ae(200)
    norm = ObsNormalizer(np.full(2, 3.0), np.full(2, 2.0))
    fit = P.fit_predictor(d_ae, small(0.9, steps=2), normalizer=norm, progress=False)
    torch.testing.assert_close(fit.model.normalizer.mean, torch.full((2,), 3.0))


def test_fit_predictor_on_relabelled_data():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(300, 3)).astype(np.float32)
    ds = OfflineDataset(observations=obs, actions=np.zeros((300, 1)), rewards=rng.normal(size=300),
                        next_observations=obs, terminals=np.zeros(300, bool),
                        timeouts=np.arange(300) % 50 == 49)
    d_ae = relabel(ds, lambda o: o[:, 0], GAEConfig(lam=0.0), gamma=0.99)
    fit = P.fit_predictor(d_ae, small(0.98, steps=5), progress=False)
    assert fit.model.predict(obs).shape == (300,)


@pytest.mark.parametrize("kw, match", [(dict(sigma2=1.0), "sigma2"), (dict(sigma2=0.0), "sigma2"),
                                       (dict(steps=0), "steps"), (dict(batch_size=True), "batch_size"),
                                       (dict(lr=-1.0), "lr")])
def test_fit_predictor_bad_input(kw, match):
    d_ae, _ = two_state_ae(20)
    with pytest.raises(ValueError, match=match):
        PredictorConfig(**(dict(sigma2=0.9) | kw))
    with pytest.raises(ValueError, match="AEDataset"):
        P.fit_predictor(d_ae.dataset, PredictorConfig(steps=1))
    with pytest.raises(ValueError, match="cfg must be a PredictorConfig"):
        P.fit_predictor(d_ae, {"sigma2": 0.9})


def test_presets():
    paper = preset("paper").predictor
    assert paper.sigma2 == 0.98 and paper.batch_size == 512 and paper.weight_decay == 5e-4
    assert preset("lesson").predictor.steps <= 5000


def test_binned_expectile_is_exact_per_bin():
    rng = np.random.default_rng(0)
    keys = rng.uniform(0, 10, 5000)
    adv = rng.normal(size=5000) + keys
    centres, c, at = P.binned_expectile(keys, adv, 0.9, n_bins=10)
    assert centres.shape == c.shape == (10,) and at.shape == (5000,)
    bins = P.quantile_bins(keys, 10)
    assert np.bincount(bins).min() >= 490  # about equal counts
    for b in range(10):
        assert c[b] == pytest.approx(expectile(adv[bins == b], 0.9), rel=1e-12)
    assert np.all(np.diff(centres) > 0)
    _, c5, _ = P.binned_expectile(keys, adv, 0.5, n_bins=10)
    assert np.all(c > c5)
    with pytest.raises(ValueError, match="sigma2"):
        P.binned_expectile(keys, adv, 1.2)
    with pytest.raises(ValueError, match="n_bins"):
        P.binned_expectile(keys, adv, 0.9, n_bins=0)
