"""The training loop: loss goes down, checkpoints are safe, resume is exact (weights and learning curve),
the one update (clipping or not, optimiser groups, the after_update hook)."""
import copy
import time
from dataclasses import replace

import numpy as np
import pytest
import torch

from cgm_lite.agents.bc import BCPolicy
from cgm_lite.agents.iql import IQL
from cgm_lite.config import MLP_TRAIN, IQLConfig, TrainConfig, preset
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.transitions import TransitionSampler
from cgm_lite.experiments.train import (CHECKPOINT_FORMAT, check_same_settings, cosine_factor, load_checkpoint,
                                        make_optimizer, train, update_step)
from cgm_lite.mdi.cgm import CGM
from cgm_lite.mdi.windows import WindowSampler
from tests.toys import mlp_cfg, state_dicts_equal, transition_batch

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
    model = BCPolicy(mlp_cfg(hidden=64, obs_dim=5, act_dim=2))
    res = train(model, TransitionSampler(ds), TrainConfig(steps=200, batch_size=32, lr=3e-3, warmup_steps=10),
                progress=False)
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
    assert state["format"] == CHECKPOINT_FORMAT == "cgm_lite-checkpoint-3" and state["seed"] == 0
    assert state["train_config"]["steps"] == 12 and "seed" not in state["train_config"]
    assert state["model_config"]["embed_dim"] == 16
    assert state["curve"] == [] and set(state["clock"]) == {"seconds", "cpu_seconds"}  # no evaluate given
    assert state["clock"]["cpu_seconds"] > 0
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


def test_grad_clip_none_accepted_and_validated():
    assert TrainConfig(grad_clip=None).grad_clip is None
    with pytest.raises(ValueError, match=r"grad_clip must be a number > 0.0 \(or None\), got -1"):
        TrainConfig(grad_clip=-1)


# ----------------------------------------------------------------------------- the one update

class Quadratic(torch.nn.Module):
    """loss = scale * sum(w^2) / 2 (gradient scale * w), and an after_update hook that records the weights."""

    def __init__(self, w, scale=1.0):
        super().__init__()
        self.w = torch.nn.Parameter(torch.tensor(w, dtype=torch.float64))
        self.scale, self.hooks = scale, []

    def loss(self, batch):
        return self.scale * self.w.pow(2).sum() / 2

    def after_update(self):
        self.hooks.append(self.w.detach().clone())


def sgd(model, lr=1.0):
    opt = torch.optim.SGD(model.parameters(), lr=lr)
    return opt, torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 1.0)


def test_update_step_clips_or_not():
    """grad = 1e3 * w (norm 5e3): clipped to 0.25 the SGD step is 0.25 w / |w|; without a clip, 1e3 w."""
    w0 = [3.0, 4.0]
    clipped, free = Quadratic(w0, 1e3), Quadratic(w0, 1e3)
    loss = update_step(clipped, None, *sgd(clipped), TrainConfig(grad_clip=0.25))
    assert loss.item() == pytest.approx(1e3 * 25 / 2) and not loss.requires_grad
    update_step(free, None, *sgd(free), TrainConfig(grad_clip=None))
    assert clipped.w.grad.norm().item() == pytest.approx(0.25)
    assert free.w.grad.norm().item() == pytest.approx(5e3)
    torch.testing.assert_close(clipped.w.detach(), torch.tensor([3.0 - 0.15, 4.0 - 0.2], dtype=torch.float64))
    torch.testing.assert_close(free.w.detach(), torch.tensor([3.0 - 3e3, 4.0 - 4e3], dtype=torch.float64))


def test_train_clips_only_with_a_grad_clip():
    """The whole loop: after one update the gradient left on the weights has the clipped norm or the raw one."""
    ds = toy_dataset(50)
    norms = {}
    for clip in (0.25, None):
        m = Quadratic([30.0, 40.0], 100.0)
        train(m, TransitionSampler(ds), TrainConfig(steps=1, grad_clip=clip, warmup_steps=0), progress=False)
        norms[clip] = m.w.grad.norm().item()
    assert norms[0.25] == pytest.approx(0.25) and norms[None] == pytest.approx(5000.0)


def test_after_update_runs_once_per_update_after_the_step():
    m = Quadratic([1.0, -2.0])
    opt, sched = sgd(m, lr=0.5)
    cfg = TrainConfig(grad_clip=None)
    for k in range(3):
        update_step(m, None, opt, sched, cfg)
        assert len(m.hooks) == k + 1
        assert torch.equal(m.hooks[-1], m.w.detach())  # it saw the updated weights
    # SGD on w^2 / 2 with lr 0.5 halves w each step
    torch.testing.assert_close(torch.stack(m.hooks), torch.tensor([[0.5, -1.0], [0.25, -0.5], [0.125, -0.25]],
                                                                  dtype=torch.float64))


def test_after_update_count_in_train_and_across_a_resume(tmp_path):
    ds = toy_dataset(50)
    cfg = TrainConfig(steps=7, warmup_steps=0, checkpoint_every=100)
    m = Quadratic([1.0, 2.0])
    train(m, TransitionSampler(ds), cfg, progress=False)
    assert len(m.hooks) == 7
    a = Quadratic([1.0, 2.0])
    train(a, TransitionSampler(ds), cfg, out_dir=tmp_path, progress=False, stop_after=3)
    b = Quadratic([1.0, 2.0])
    train(b, TransitionSampler(ds), cfg, out_dir=tmp_path, progress=False)
    assert (len(a.hooks), len(b.hooks)) == (3, 4) and torch.equal(b.w, m.w)


def test_a_model_without_after_update_trains():
    bc = BCPolicy(mlp_cfg(obs_dim=5, act_dim=2))
    assert not hasattr(bc, "after_update")
    res = train(bc, TransitionSampler(toy_dataset(50)), TrainConfig(steps=2, batch_size=4), progress=False)
    assert res.steps == 2 and len(res.losses) == 2


class TwoGroups(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.a, self.b, self.c = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2), torch.nn.Linear(2, 1)

    def optimizer_groups(self):
        return [{"params": self.a.parameters()},  # a generator: make_optimizer must take it whole
                {"params": list(self.b.parameters()), "lr_scale": 0.1},
                {"params": self.c.parameters(), "lr_scale": 2.0}]


def test_make_optimizer_honours_the_groups():
    m = TwoGroups()
    opt, sched = make_optimizer(m, TrainConfig(lr=1e-3, warmup_steps=0, weight_decay=0.0))
    assert [g["lr"] for g in opt.param_groups] == [pytest.approx(x) for x in (1e-3, 1e-4, 2e-3)]
    assert [len(g["params"]) for g in opt.param_groups] == [2, 2, 2]
    assert opt.param_groups[1]["params"][0] is m.b.weight
    # the warm-up scales each group from its own rate: step 0 of 4 is a quarter
    opt, sched = make_optimizer(m, TrainConfig(lr=1e-3, warmup_steps=4))
    assert [g["lr"] for g in opt.param_groups] == [pytest.approx(x) for x in (2.5e-4, 2.5e-5, 5e-4)]
    for _ in range(5):
        opt.step()
        sched.step()
    assert [g["lr"] for g in opt.param_groups] == [pytest.approx(x) for x in (1e-3, 1e-4, 2e-3)]
    # without optimizer_groups: one group at the training rate
    opt, _ = make_optimizer(torch.nn.Linear(2, 2), TrainConfig(lr=1e-3, warmup_steps=0))
    assert len(opt.param_groups) == 1 and opt.param_groups[0]["lr"] == pytest.approx(1e-3)


def test_cosine_factor_is_torchs_cosine_annealing():
    """Our factor against torch's CosineAnnealingLR (eta_min 0), step by step, and the hand values."""
    opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    ref = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=8)
    for t in range(9):
        assert cosine_factor(t, 8) == pytest.approx(opt.param_groups[0]["lr"], abs=1e-12)
        opt.step()
        ref.step()
    assert (cosine_factor(0, 8), cosine_factor(4, 8), cosine_factor(8, 8), cosine_factor(12, 8)) == \
        (1.0, pytest.approx(0.5), pytest.approx(0.0), pytest.approx(0.0))  # held at 0 after the run


def test_make_optimizer_decays_a_cosine_group_over_the_run_and_refuses_an_unknown_schedule():
    class Cos(TwoGroups):
        def optimizer_groups(self):
            return [{"params": self.a.parameters()}, {"params": self.b.parameters(), "schedule": "cosine"}]
    opt, sched = make_optimizer(Cos(), TrainConfig(lr=1e-3, warmup_steps=2, steps=10))
    lrs = []
    for _ in range(11):
        lrs.append([g["lr"] for g in opt.param_groups])
        opt.step()
        sched.step()
    # the constant group: the warm-up (half, then whole); the cosine one: the warm-up times (1 + cos(pi t / 10)) / 2
    assert [x[0] for x in lrs] == [pytest.approx(v) for v in [5e-4] + [1e-3] * 10]
    assert lrs[0][1] == pytest.approx(5e-4 * 1.0) and lrs[5][1] == pytest.approx(1e-3 * 0.5)
    assert lrs[10][1] == pytest.approx(0.0, abs=1e-12)

    class Bad(TwoGroups):
        def optimizer_groups(self):
            return [{"params": self.a.parameters(), "schedule": "linear"}]
    with pytest.raises(ValueError, match="schedule must be one of 'constant', 'cosine', got 'linear'"):
        make_optimizer(Bad(), TrainConfig())
    with pytest.raises(ValueError, match="actor_schedule must be one of 'constant', 'cosine', got 'step'"):
        IQLConfig(actor_schedule="step")


def test_iql_with_a_constant_actor_trains_as_one_group_did():
    """IQL's two optimiser groups (critics; policy with its schedule), constant: exactly the weights of
    the one group over all its parameters that it had before the groups existed."""
    torch.manual_seed(0)
    a = IQL(mlp_cfg())
    b = copy.deepcopy(a)
    cfg = TrainConfig(lr=3e-4, warmup_steps=0, weight_decay=0.0, steps=30)
    opt_a, sched_a = make_optimizer(a, cfg)
    opt_b = torch.optim.AdamW(list(b.parameters()), lr=3e-4, betas=cfg.betas, weight_decay=0.0, fused=True)
    sched_b = torch.optim.lr_scheduler.LambdaLR(opt_b, lambda s: 1.0)
    for i in range(30):
        batch = transition_batch(32, seed=i, dtype=torch.float32)
        update_step(a, batch, opt_a, sched_a, cfg)
        update_step(b, batch, opt_b, sched_b, cfg)
    assert state_dicts_equal(a, b)
    c = IQL(mlp_cfg(), IQLConfig(actor_schedule="cosine"))  # the schedule goes with the policy's group only
    groups = c.optimizer_groups()
    assert [g.get("schedule", "constant") for g in groups] == ["constant", "cosine"]
    assert groups[1]["params"] == list(c.policy.parameters())


def test_a_setting_added_since_the_checkpoint_counts_as_its_default():
    now = preset("lesson", "iql").to_dict()
    before = copy.deepcopy(now)
    del before["iql"]["actor_schedule"]  # a checkpoint written before the setting existed
    check_same_settings({"run_config": before}, {"run_config": now}, "ck.pt")  # its default: the same run
    cosine = preset("lesson", "iql").override({"iql": {"actor_schedule": "cosine"}}).to_dict()
    with pytest.raises(ValueError, match=r"iql.actor_schedule: 'constant' in the checkpoint, 'cosine' now"):
        check_same_settings({"run_config": before}, {"run_config": cosine}, "ck.pt")


def test_mlp_agents_ignore_bf16_autocast():
    """The MLP agents compute their losses in fp32 even when the loop asks for bf16; a bare MLP under
    autocast, for contrast, does not."""
    torch.manual_seed(0)
    b = transition_batch(16, dtype=torch.float32)
    for model in (IQL(mlp_cfg()), BCPolicy(mlp_cfg())):
        with torch.autocast("cpu", dtype=torch.bfloat16):
            lo = model.loss(b)
        assert lo.item() == model.loss(b).item()
    bare = BCPolicy(mlp_cfg()).net
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert bare(b.states).dtype == torch.bfloat16


# ----------------------------------------------------------------------------- learning curves

MLP_CFG = TrainConfig(**MLP_TRAIN | {"steps": 10, "batch_size": 16, "checkpoint_every": 4})


def weights_score(model, step):
    """A cheap stand-in for the MuJoCo evaluation: a function of the weights at that step."""
    w = torch.cat([p.detach().reshape(-1) for p in model.parameters()])
    return {"normalized_mean": round(float(w.sum()), 6), "w_norm": round(float(w.norm()), 6), "step_seen": step}


def iql_setup(seed=0):
    torch.manual_seed(seed)
    return IQL(mlp_cfg(hidden=16)), TransitionSampler(toy_dataset(200), seed=seed)


def test_curve_points_at_every_eval_every_and_the_end():
    m, s = iql_setup()
    res = train(m, s, MLP_CFG, progress=False, evaluate=weights_score, eval_every=3)
    assert [p["step"] for p in res.curve] == [3, 6, 9, 10]
    assert all(p["step_seen"] == p["step"] for p in res.curve)
    assert all({"step", "normalized_mean", "w_norm", "seconds", "cpu_seconds"} <= set(p) for p in res.curve)
    assert len({p["normalized_mean"] for p in res.curve}) == 4  # the weights moved between the points
    assert res.curve[-1]["normalized_mean"] == weights_score(m, 10)["normalized_mean"]  # the final weights
    secs = [p["cpu_seconds"] for p in res.curve]
    assert secs == sorted(secs)
    # no evaluate, or eval_every 0: no curve
    assert train(*iql_setup(), MLP_CFG, progress=False).curve == []
    assert train(*iql_setup(), MLP_CFG, progress=False, evaluate=weights_score, eval_every=0).curve == []


def test_exact_resume_of_an_mlp_agent_and_its_curve(tmp_path):
    m1, s1 = iql_setup()
    full = train(m1, s1, MLP_CFG, out_dir=tmp_path / "a", progress=False, evaluate=weights_score, eval_every=3)
    m2, s2 = iql_setup()
    part = train(m2, s2, MLP_CFG, out_dir=tmp_path / "b", progress=False, evaluate=weights_score, eval_every=3,
                 stop_after=5)
    assert part.steps == 5 and [p["step"] for p in part.curve] == [3]
    m3, s3 = iql_setup()
    rest = train(m3, s3, MLP_CFG, out_dir=tmp_path / "b", progress=False, evaluate=weights_score, eval_every=3)
    assert rest.steps == 10 and rest.losses == full.losses
    assert state_dicts_equal(m1, m3)  # the Polyak targets included
    scores = lambda r: [(p["step"], p["normalized_mean"], p["w_norm"]) for p in r.curve]  # noqa: E731
    assert scores(rest) == scores(full) and len(scores(full)) == 4
    # the curve is in the checkpoint; a finished run returns it unchanged when called again
    stored = load_checkpoint(tmp_path / "b" / "checkpoint.pt")
    assert stored["curve"] == rest.curve
    m4, s4 = iql_setup()
    again = train(m4, s4, MLP_CFG, out_dir=tmp_path / "b", progress=False, evaluate=weights_score, eval_every=3)
    assert again.steps == 10 and again.curve == rest.curve and state_dicts_equal(m4, m1)
    # the training clock goes on across the interruption
    assert rest.curve[1]["cpu_seconds"] >= rest.curve[0]["cpu_seconds"]
    assert stored["clock"]["cpu_seconds"] >= rest.curve[-1]["cpu_seconds"] - 0.005  # the curve rounds to 0.01


def test_an_interruption_during_an_evaluation_does_not_lose_its_point(tmp_path):
    m1, s1 = iql_setup()
    full = train(m1, s1, MLP_CFG, progress=False, evaluate=weights_score, eval_every=3)
    calls = []

    def interrupted(model, step):  # Ctrl-C while the second point (step 6) is evaluated
        calls.append(step)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return weights_score(model, step)

    m2, s2 = iql_setup()
    with pytest.raises(KeyboardInterrupt):
        train(m2, s2, MLP_CFG, out_dir=tmp_path, progress=False, evaluate=interrupted, eval_every=3)
    assert [p["step"] for p in load_checkpoint(tmp_path / "checkpoint.pt")["curve"]] == [3]
    m3, s3 = iql_setup()
    rest = train(m3, s3, MLP_CFG, out_dir=tmp_path, progress=False, evaluate=weights_score, eval_every=3)
    strip = lambda r: [(p["step"], p["normalized_mean"]) for p in r.curve]  # noqa: E731
    assert strip(rest) == strip(full)  # the point at step 6 was evaluated on resume


def test_the_clock_leaves_out_the_evaluations():
    """Each evaluation burns 0.1 s of CPU; the few tiny updates take far less, and so do the clocks."""
    def slow(model, step):
        t = time.process_time()
        while time.process_time() - t < 0.1:
            pass
        return {"normalized_mean": 0.0}

    torch.manual_seed(0)
    m = Quadratic([1.0, 2.0])
    t0 = time.process_time()
    res = train(m, TransitionSampler(toy_dataset(50)), TrainConfig(steps=6, warmup_steps=0), progress=False,
                evaluate=slow, eval_every=2)
    assert time.process_time() - t0 >= 0.3  # three evaluations ran
    assert [p["step"] for p in res.curve] == [2, 4, 6]
    assert res.curve[-1]["cpu_seconds"] < 0.1 and res.curve[-1]["seconds"] < 0.1


def test_resume_refuses_other_settings_but_allows_a_longer_run(tmp_path):
    from cgm_lite.config import preset as _preset
    m, s = setup()
    cfg = _preset("lesson").to_dict()
    train(m, s, CFG, out_dir=tmp_path, progress=False, extra={"run_config": cfg})
    other = _preset("lesson").override({"iql": {"expectile": 0.9}}).to_dict()
    with pytest.raises(ValueError, match=r"other settings \(iql.expectile: 0.7 in the checkpoint, 0.9 now\)"):
        train(m, s, CFG, out_dir=tmp_path, progress=False, extra={"run_config": other})
    longer = _preset("lesson").override({"train": {"steps": 99}}).to_dict()
    train(m, s, CFG, out_dir=tmp_path, progress=False, extra={"run_config": longer})  # accepted


# ---- precision: "auto" decided once, at the start, and kept by a resume ----

AMX = "Intel(R) Xeon(R) Platinum 8480+, bf16 units: amx_bf16 avx512_bf16"
NO_UNITS = "AMD EPYC, no bf16 units"


def test_choose_bf16_takes_bf16_only_on_a_cpu_with_bf16_units_unless_forced():
    from cgm_lite.utils import choose_bf16
    assert choose_bf16("auto", AMX)[0] is True and "has bf16 units" in choose_bf16("auto", AMX)[1]
    use, why = choose_bf16("auto", NO_UNITS)
    assert use is False and why.startswith("fp32 (auto: this CPU has no bf16 units") and NO_UNITS in why
    assert choose_bf16(True, NO_UNITS) == (True, "bf16 autocast (asked for)")
    assert choose_bf16(False, AMX) == (False, "fp32 (asked for)")
    with pytest.raises(ValueError, match="bf16 must be true"):
        choose_bf16(1, AMX)


def test_auto_precision_is_recorded_and_a_resume_keeps_it_on_another_cpu(tmp_path, monkeypatch):
    """A run started with "auto" on a CPU with bf16 units trains under bf16 autocast; resumed on a CPU
    without them it goes on in bf16 and ends bit-identical to an uninterrupted bf16 run (not to an fp32 one)."""
    import cgm_lite.utils as U
    auto, bf16, fp32 = (replace(CFG, bf16=b) for b in ("auto", True, False))
    m_bf, s_bf = setup()
    ref = train(m_bf, s_bf, bf16, out_dir=tmp_path / "bf16", progress=False)
    m_fp, s_fp = setup()
    train(m_fp, s_fp, fp32, out_dir=tmp_path / "fp32", progress=False)
    assert not state_dicts_equal(m_bf, m_fp)  # the two precisions give other weights: the test can tell

    monkeypatch.setattr(U, "cpu_description", lambda cpuinfo=None: AMX)
    m1, s1 = setup()
    part = train(m1, s1, auto, out_dir=tmp_path / "auto", progress=False, stop_after=5)
    assert part.precision["bf16"] is True and "has bf16 units" in part.precision["why"]
    assert load_checkpoint(tmp_path / "auto" / "checkpoint.pt")["precision"]["bf16"] is True
    monkeypatch.setattr(U, "cpu_description", lambda cpuinfo=None: NO_UNITS)
    m2, s2 = setup()
    rest = train(m2, s2, auto, out_dir=tmp_path / "auto", progress=False)
    assert rest.precision["bf16"] is True and rest.precision["why"].endswith("kept from the checkpoint")
    assert rest.losses == ref.losses and state_dicts_equal(m2, m_bf)
    m3, s3 = setup()  # a fresh "auto" run on the CPU without units trains in fp32
    fresh = train(m3, s3, auto, out_dir=tmp_path / "auto2", progress=False)
    assert fresh.precision["bf16"] is False and state_dicts_equal(m3, m_fp)


def test_a_checkpoint_without_a_recorded_precision_keeps_the_one_it_trained_in():
    from cgm_lite.experiments.train import run_precision
    old = {"train_config": {"bf16": True}}  # written before the rule: a True / False setting
    assert run_precision(TrainConfig(bf16="auto"), old)["bf16"] is True
    assert run_precision(TrainConfig(bf16="auto"), {"train_config": {"bf16": False}})["bf16"] is False


def test_peek_precision_reads_the_checkpoint_a_command_would_resume(tmp_path, monkeypatch):
    import cgm_lite.utils as U
    from cgm_lite.experiments.train import peek_precision
    auto = replace(CFG, bf16="auto")
    monkeypatch.setattr(U, "cpu_description", lambda cpuinfo=None: NO_UNITS)
    assert peek_precision(auto, tmp_path / "none") == {"bf16": False, "why": U.choose_bf16("auto", NO_UNITS)[1]}
    m, s = setup()
    monkeypatch.setattr(U, "cpu_description", lambda cpuinfo=None: AMX)
    train(m, s, auto, out_dir=tmp_path / "run", progress=False, stop_after=2)
    monkeypatch.setattr(U, "cpu_description", lambda cpuinfo=None: NO_UNITS)
    assert peek_precision(auto, tmp_path / "run")["bf16"] is True


def test_seconds_per_update_times_a_copy_and_leaves_model_and_rngs_alone():
    from cgm_lite.agents.registry import probe_batch
    from cgm_lite.experiments.train import seconds_per_update
    m, _ = setup()
    before = copy.deepcopy(m.state_dict())
    rng = torch.get_rng_state()
    batch = probe_batch("windows", 8, 5, 5, 2)
    sec = seconds_per_update(m, batch, CFG, updates=3, warmup=1)
    assert 0 < sec < 5
    assert all(torch.equal(a, b) for a, b in zip(before.values(), m.state_dict().values()))
    assert torch.equal(rng, torch.get_rng_state())


# ---- interrupts: a signal mid-update is held until the update is whole; a resume is exact

@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_in_the_middle_of_an_update_leaves_an_exactly_resumable_checkpoint(tmp_path, sig):
    """The signal arrives inside model.loss of update 6, after the batch was drawn (the sampler's RNG has
    moved) and before the optimiser step. The run stops after that update, with a checkpoint from which the
    rerun ends bit-identical to an uninterrupted run; SIGTERM (a kill) saves as Ctrl-C does."""
    import signal as S
    before = {k: S.getsignal(k) for k in (S.SIGINT, S.SIGTERM)}
    m_ref, s_ref = setup()
    full = train(m_ref, s_ref, CFG, out_dir=tmp_path / "ref", progress=False)
    m1, s1 = setup()
    calls = {"n": 0}
    loss = m1.loss

    def loss_with_a_signal(batch):
        calls["n"] += 1
        if calls["n"] == 6:
            S.raise_signal(getattr(S, sig))
        return loss(batch)
    m1.loss = loss_with_a_signal
    with pytest.raises(KeyboardInterrupt):
        train(m1, s1, CFG, out_dir=tmp_path / "cut", progress=False)
    state = load_checkpoint(tmp_path / "cut" / "checkpoint.pt")
    assert state["step"] == 6  # the update under way finished, then the run stopped
    m2, s2 = setup()
    rest = train(m2, s2, CFG, out_dir=tmp_path / "cut", progress=False)
    assert rest.losses == full.losses and state_dicts_equal(m2, m_ref)
    assert {k: S.getsignal(k) for k in (S.SIGINT, S.SIGTERM)} == before  # the handlers are restored


def test_held_signals_interrupt_at_once_on_a_second_signal():
    import signal as S

    from cgm_lite.experiments.train import HeldSignals
    with HeldSignals() as held:
        S.raise_signal(S.SIGINT)          # noted, not raised
        assert held.pending == S.SIGINT
        with pytest.raises(KeyboardInterrupt):
            S.raise_signal(S.SIGINT)      # a second one: at once
    with pytest.raises(KeyboardInterrupt):
        held.check()


def test_an_empty_or_truncated_checkpoint_is_named_not_a_crash_of_the_error_path(tmp_path):
    (tmp_path / "empty.pt").write_bytes(b"")
    with pytest.raises(ValueError, match=r"empty.pt is not a readable cgm_lite checkpoint \(\w+"):
        load_checkpoint(tmp_path / "empty.pt")
    m, s = setup()
    train(m, s, CFG, out_dir=tmp_path / "run", progress=False)
    data = (tmp_path / "run" / "checkpoint.pt").read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="cut.pt is not a readable cgm_lite checkpoint"):
        load_checkpoint(tmp_path / "cut.pt")
