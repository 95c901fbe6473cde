"""The training loop: loss goes down, checkpoints are safe, resume is exact."""
import numpy as np
import pytest
import torch

from cgm_lite.agents.bc import BCPolicy
from cgm_lite.config import TrainConfig, preset
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.experiments.train import CHECKPOINT_FORMAT, load_checkpoint, train
from cgm_lite.mdi.cgm import CGM
from cgm_lite.mdi.windows import WindowSampler

LESSON = preset("lesson").model  # 64 wide, 1 layer: the small model these tests were written for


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
    model = CGM(LESSON.sized(5, 2, embed_dim=16, context=5))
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
    model = BCPolicy(LESSON.sized(5, 2))
    res = train(model, WindowSampler(ds, cond=np.zeros(len(ds)), context=1),
                TrainConfig(steps=200, batch_size=32, lr=3e-3, warmup_steps=10), progress=False)
    assert np.mean(res.losses[-20:]) < 0.3 * np.mean(res.losses[:20])


def test_the_seed_is_recorded_and_changes_the_run(tmp_path):
    # the seed is recorded in the checkpoint; different seeds give different runs
    m1, s1 = setup()
    a = train(m1, s1, CFG, seed=1, out_dir=tmp_path / "a", progress=False)
    m2, s2 = setup()
    b = train(m2, s2, CFG, seed=2, out_dir=tmp_path / "b", progress=False)
    assert a.losses != b.losses
    assert load_checkpoint(tmp_path / "a" / "checkpoint.pt")["seed"] == 1
    assert load_checkpoint(tmp_path / "b" / "checkpoint.pt")["seed"] == 2


def test_checkpoint_is_safe_and_checked(tmp_path):
    m, s = setup()
    train(m, s, CFG, seed=0, out_dir=tmp_path, progress=False)
    state = load_checkpoint(tmp_path / "checkpoint.pt")  # weights_only=True inside
    assert state["step"] == 12 and state["model_class"] == "CGM"
    assert state["format"] == CHECKPOINT_FORMAT == "cgm_lite-checkpoint-2" and state["seed"] == 0
    assert state["train_config"]["steps"] == 12 and "seed" not in state["train_config"]
    assert state["model_config"]["embed_dim"] == 16
    other = CGM(LESSON.sized(5, 2, embed_dim=32, context=5))
    with pytest.raises(ValueError, match="another model: embed_dim: 16 in the checkpoint, 32 here"):
        train(other, s, CFG, out_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match="exists: pass resume=True"):
        train(m, s, CFG, out_dir=tmp_path, progress=False, resume=False)
    with pytest.raises(ValueError, match="trained with seed 0, not 3: resume it with the same seed"):
        train(m, s, CFG, seed=3, out_dir=tmp_path, progress=False)
    (tmp_path / "checkpoint.pt").write_bytes((tmp_path / "checkpoint.pt").read_bytes()[:500])
    with pytest.raises(ValueError, match="not a readable cgm_lite checkpoint"):
        load_checkpoint(tmp_path / "checkpoint.pt")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "none.pt")
    torch.save({"hello": 1}, tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match="is not a cgm_lite checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")


def test_bad_config():
    with pytest.raises(ValueError, match="steps must be a positive integer, got 0"):
        TrainConfig(steps=0)
    with pytest.raises(ValueError, match="warmup_steps must be a non-negative integer"):
        TrainConfig(warmup_steps=-1)
    with pytest.raises(ValueError, match="grad_clip"):
        TrainConfig(grad_clip=0.0)
    with pytest.raises(ValueError, match=r"preset must be one of .*'lesson'.*, got 'fast'"):
        preset("fast")
    assert preset("paper").train.warmup_steps == 10_000 and preset("paper").train.grad_clip == 0.25
    assert TrainConfig(betas=[0.8, 0.9]).betas == (0.8, 0.9)  # stored as a tuple (hashable, frozen)
    m, s = setup()
    with pytest.raises(ValueError, match="cfg must be a TrainConfig"):
        train(m, s, {"steps": 3}, progress=False)
