"""The training loop: loss goes down, checkpoints are safe, resume is exact."""
import numpy as np
import pytest
import torch

from cgm_lite.baselines import BCPolicy
from cgm_lite.cgm import CGM
from cgm_lite.dataset import OfflineDataset
from cgm_lite.presets import make_config
from cgm_lite.train import TrainConfig, load_checkpoint, train, train_preset
from cgm_lite.windows import WindowSampler


def toy_dataset(n=400, seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, 5)).astype(np.float32)
    act = np.tanh(obs[:, :2] * 0.8).astype(np.float32)  # a learnable policy
    term = np.zeros(n, bool)
    term[49::50] = True
    return OfflineDataset(obs, act, rng.normal(size=n), rng.normal(size=(n, 5)), term, np.zeros(n, bool))


def setup(seed=0):
    torch.manual_seed(seed)
    ds = toy_dataset()
    model = CGM(make_config("lesson", 5, 2, embed_dim=16, context=5))
    return model, WindowSampler(ds, cond=np.zeros(len(ds)), context=5, seed=seed)


CFG = TrainConfig(steps=12, batch_size=8, lr=1e-3, warmup_steps=3, checkpoint_every=4, log_every=4)


def test_exact_resume_matches_uninterrupted_run(tmp_path):
    m1, s1 = setup()
    full = train(m1, s1, CFG, out_dir=tmp_path / "a", progress=False)
    m2, s2 = setup()
    part = train(m2, s2, CFG, out_dir=tmp_path / "b", progress=False, stop_after=7)
    assert part.steps == 7
    m3, s3 = setup()  # a fresh process would rebuild the model the same way
    rest = train(m3, s3, CFG, out_dir=tmp_path / "b", progress=False)
    assert rest.steps == 12 and rest.losses == full.losses
    for (k, a), b in zip(m1.state_dict().items(), m3.state_dict().values()):
        assert torch.equal(a, b), k


def test_loss_goes_down():
    torch.manual_seed(0)
    ds = toy_dataset()
    model = BCPolicy(make_config("lesson", 5, 2))
    res = train(model, WindowSampler(ds, cond=np.zeros(len(ds)), context=1),
                TrainConfig(steps=200, batch_size=32, lr=3e-3, warmup_steps=10), progress=False)
    assert np.mean(res.losses[-20:]) < 0.3 * np.mean(res.losses[:20])


def test_checkpoint_is_safe_and_checked(tmp_path):
    m, s = setup()
    train(m, s, CFG, out_dir=tmp_path, progress=False)
    state = load_checkpoint(tmp_path / "checkpoint.pt")  # weights_only=True inside
    assert state["step"] == 12 and state["model_class"] == "CGM"
    other = CGM(make_config("lesson", 5, 2, embed_dim=32, context=5))
    with pytest.raises(ValueError, match="another model: embed_dim: 16 in the checkpoint, 32 here"):
        train(other, s, CFG, out_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match="exists: pass resume=True"):
        train(m, s, CFG, out_dir=tmp_path, progress=False, resume=False)
    (tmp_path / "checkpoint.pt").write_bytes((tmp_path / "checkpoint.pt").read_bytes()[:500])
    with pytest.raises(ValueError, match="not a readable cgm_lite checkpoint"):
        load_checkpoint(tmp_path / "checkpoint.pt")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "none.pt")
    torch.save({"hello": 1}, tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match="is not a cgm_lite checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")


def test_bad_config():
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        TrainConfig(steps=0)
    with pytest.raises(ValueError, match="unknown preset 'fast'"):
        train_preset("fast")
    assert train_preset("paper").warmup_steps == 10_000 and train_preset("paper").grad_clip == 0.25
