"""The one config system: the two presets, RunConfig.override, validation, MDIConfig.sized."""
import dataclasses

import pytest

from cgm_lite import config as C
from cgm_lite.config import (GAEConfig, MDIConfig, PredictorConfig, RunConfig, TrainConfig, ValueConfig,
                             preset)


# ----------------------------------------------------------------------------- the presets

def test_lesson_and_paper_differ_where_documented():
    lesson, paper = preset("lesson"), preset("paper")
    assert isinstance(lesson, RunConfig) and lesson.preset == "lesson" and paper.preset == "paper"
    # the model: lesson 64 wide / 1 layer, paper ACT's actor 128 / 2, both 2 heads, context 20, dropout 0.1
    assert (lesson.model.embed_dim, lesson.model.n_layers) == (64, 1)
    assert (paper.model.embed_dim, paper.model.n_layers) == (128, 2)
    for m in (lesson.model, paper.model):
        assert (m.n_heads, m.context, m.dropout, m.conv_window) == (2, 20, 0.1, 6)
        assert (m.obs_dim, m.act_dim) == (0, 0)  # the data's sizes come later (sized())
    # the training loop: the paper's reported settings
    t = paper.train
    assert (t.lr, t.warmup_steps, t.grad_clip, t.batch_size, t.steps) == (1e-4, 10_000, 0.25, 64, 300_000)
    assert (t.weight_decay, t.betas) == (1e-4, (0.9, 0.999))
    assert (lesson.train.lr, lesson.train.warmup_steps, lesson.train.steps) == (1e-3, 200, 3000)
    assert lesson.train.grad_clip == 0.25 and lesson.train.batch_size == 64   # unchanged by the lesson
    # the advantage module: ACT's settings
    assert (paper.value.steps, paper.value.tau, paper.value.hidden, paper.value.n_layers) == (200_000, 5e-3,
                                                                                          256, 3)
    assert (paper.predictor.batch_size, paper.predictor.weight_decay, paper.predictor.sigma2) == (512, 5e-4,
                                                                                              0.98)
    assert paper.predictor.steps == 500_000 and paper.gae == GAEConfig() and paper.gae.lam == 0.0
    assert lesson.value.steps == 3000 and lesson.value.tau == 0.05 and lesson.predictor.steps == 2000
    assert lesson.gae == paper.gae  # the lesson keeps ACT's relabelling


def test_dataclass_defaults_are_the_paper_preset():
    assert preset("paper") == RunConfig()
    assert RunConfig().value == ValueConfig() and RunConfig().train == TrainConfig()
    assert set(C.PRESETS) == {"lesson", "paper"}


def test_unknown_preset_names_the_valid_ones():
    with pytest.raises(ValueError) as e:
        preset("huge")
    msg = str(e.value)
    assert msg.startswith("preset must be one of") and "'lesson'" in msg and "'paper'" in msg
    assert msg.endswith("got 'huge'")


def test_configs_are_frozen_and_carry_no_seed():
    cfg = preset("lesson")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.train.steps = 5
    for cls in (ValueConfig, GAEConfig, PredictorConfig, MDIConfig, TrainConfig, RunConfig):
        assert "seed" not in {f.name for f in dataclasses.fields(cls)}, cls.__name__


# ----------------------------------------------------------------------------- override

def test_override_changes_only_what_it_names():
    base = preset("lesson")
    cfg = base.override({"train": {"steps": 5}, "gae": {"lam": 0.3}, "model": {"ablation": "c"}})
    assert cfg.train.steps == 5 and cfg.gae.lam == 0.3 and cfg.model.ablation == "c"
    assert cfg.train.lr == base.train.lr and cfg.value == base.value and cfg.preset == "lesson"
    assert base.train.steps == 3000  # the preset itself is untouched
    assert base.override({}) == base


def test_override_unknown_section_or_field_names_it():
    with pytest.raises(ValueError, match=r"unknown config section 'optim'; sections: value, gae, predictor"):
        preset("lesson").override({"optim": {"lr": 1.0}})
    with pytest.raises(ValueError, match=r"^train: .*'stepz'"):
        preset("lesson").override({"train": {"stepz": 5}})
    with pytest.raises(ValueError, match=r"^value: .*'seed'"):  # the seed is an argument, not a setting
        preset("lesson").override({"value": {"seed": 1}})


def test_override_validates_the_new_values():
    with pytest.raises(ValueError, match="steps must be a positive integer, got 0"):
        preset("lesson").override({"train": {"steps": 0}})
    with pytest.raises(ValueError, match="sigma"):
        preset("paper").override({"value": {"sigma": 1.5}})


def test_to_dict_round_trips():
    cfg = preset("lesson").override({"train": {"steps": 7}})
    d = cfg.to_dict()
    assert d["train"]["steps"] == 7 and d["preset"] == "lesson" and d["model"]["embed_dim"] == 64
    back = RunConfig(preset=d["preset"], value=ValueConfig(**d["value"]), gae=GAEConfig(**d["gae"]),
                     predictor=PredictorConfig(**d["predictor"]), model=MDIConfig(**d["model"]),
                     train=TrainConfig(**d["train"]))
    assert back == cfg


# ----------------------------------------------------------------------------- validation

@pytest.mark.parametrize("make, match", [
    (lambda: ValueConfig(sigma=0.0), "sigma"),
    (lambda: ValueConfig(gamma=1.5), "gamma"),
    (lambda: ValueConfig(steps=10.0), "steps must be a positive integer, got 10.0"),
    (lambda: ValueConfig(reward_scale="d4rl"), r"reward_scale must be a number > 0.0 \(or 'act'\)"),
    (lambda: GAEConfig(lam=-0.1), "lam"),
    (lambda: GAEConfig(normalize="std"), "normalize must be one of 'act', 'none'"),
    (lambda: PredictorConfig(sigma2=1.0), "sigma2"),
    (lambda: PredictorConfig(hidden=True), "hidden must be a positive integer, got True"),
    (lambda: MDIConfig(obs_dim=-1), "obs_dim must be a non-negative integer"),
    (lambda: MDIConfig(embed_dim=30, n_heads=4), "divisible"),
    (lambda: MDIConfig(embed_dim=7, n_heads=1), "even"),
    (lambda: MDIConfig(dropout=1.0), r"dropout must be a number in \[0.0, 1.0\)"),
    (lambda: MDIConfig(conditioning="reward"), "conditioning must be one of 'advantage', 'rtg', 'none'"),
    (lambda: MDIConfig(ablation="z"), "ablation must be one of 'a', 'b', 'c', 'd', 'e', 'f'"),
    (lambda: MDIConfig(pos_base=1.0), "pos_base"),
    (lambda: MDIConfig(cond_scale=0.0), "cond_scale"),
    (lambda: TrainConfig(lr=0.0), "lr must be a number > 0.0"),
    (lambda: TrainConfig(checkpoint_every=0), "checkpoint_every"),
    (lambda: TrainConfig(weight_decay=float("nan")), "weight_decay"),
])
def test_configs_reject_bad_values(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_good_edge_values_are_accepted():
    assert ValueConfig(reward_scale=2).reward_scale == 2 and ValueConfig(gamma=1.0).gamma == 1.0
    assert GAEConfig(lam=1.0).lam == 1.0 and MDIConfig(dropout=0.0).dropout == 0.0
    assert TrainConfig(warmup_steps=0).warmup_steps == 0
    assert MDIConfig(ablation=None).ablation is None and MDIConfig(conditioning="none").conditioning == "none"


# ----------------------------------------------------------------------------- MDIConfig.sized

def test_sized_fills_the_data_sizes_and_overrides():
    base = preset("lesson").model
    cfg = base.sized(11, 3)
    assert (cfg.obs_dim, cfg.act_dim) == (11, 3) and cfg.embed_dim == 64 and cfg.n_layers == 1
    assert (base.obs_dim, base.act_dim) == (0, 0)  # a copy
    small = base.sized(5, 2, embed_dim=16, context=4, fast=False)
    assert (small.embed_dim, small.context, small.fast, small.n_layers) == (16, 4, False, 1)
    with pytest.raises(ValueError, match="embed_dim must be even"):
        base.sized(5, 2, embed_dim=15, n_heads=1)
    with pytest.raises(ValueError, match="act_dim must be a non-negative integer"):
        base.sized(5, -2)
    with pytest.raises(TypeError):
        base.sized(5, 2, widht=3)


@pytest.mark.parametrize("build", ["cgm", "dt", "bc"])
def test_a_model_from_an_unsized_config_says_to_call_sized(build):
    from cgm_lite.agents.bc import BCPolicy
    from cgm_lite.agents.dt import DecisionTransformer
    from cgm_lite.mdi.cgm import CGM
    cls = {"cgm": CGM, "dt": DecisionTransformer, "bc": BCPolicy}[build]
    with pytest.raises(ValueError, match=r"obs_dim=0, act_dim=0: give the data's sizes with "
                                         r"cfg.sized\(obs_dim, act_dim\)"):
        cls(preset("lesson").model)
    with pytest.raises(ValueError, match="obs_dim=4, act_dim=0: give the data's sizes"):
        cls(MDIConfig(obs_dim=4))
    with pytest.raises(ValueError, match="cfg must be an MDIConfig"):
        cls({"obs_dim": 4, "act_dim": 2})
