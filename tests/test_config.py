"""The one config system: the two presets, the algorithms' recipes, RunConfig.override / to_dict /
from_dict, validation, MDIConfig.sized and MLPConfig.sized."""
import dataclasses
import json

from dataclasses import replace

import pytest

from cgm_lite import config as C
from cgm_lite.agents.bc import BCPolicy
from cgm_lite.agents.cql import CQL
from cgm_lite.agents.dt import DecisionTransformer
from cgm_lite.agents.iql import IQL
from cgm_lite.agents.rvs import RvSPolicy
from cgm_lite.config import (MLP_TRAIN, RECIPES, STAGES, CQLConfig, GAEConfig, IQLConfig, MDIConfig, MLPConfig,
                             PredictorConfig, RunConfig, TrainConfig, ValueConfig, preset)
from cgm_lite.mdi.cgm import CGM

ALL_CLASSES = (ValueConfig, GAEConfig, PredictorConfig, MDIConfig, MLPConfig, IQLConfig, CQLConfig, TrainConfig)
ALGOS = ("cgm", "cgm-noae", "dt", "act", "bc", "rvs", "iql", "cql")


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
    assert (lesson.train.lr, lesson.train.warmup_steps, lesson.train.steps) == (1e-3, 200, 20_000)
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
    assert (RunConfig().mlp, RunConfig().iql, RunConfig().cql) == (MLPConfig(), IQLConfig(), CQLConfig())
    assert set(C.PRESETS) == {"lesson", "paper"}
    # the sections, in pipeline order, are the RunConfig's fields
    assert STAGES == ("value", "gae", "predictor", "model", "mlp", "iql", "cql", "train")
    assert [f.name for f in dataclasses.fields(RunConfig)] == ["preset", *STAGES]


def test_mlp_iql_cql_defaults_are_the_published_settings():
    m = MLPConfig()
    assert (m.obs_dim, m.act_dim, m.hidden, m.n_layers, m.dropout) == (0, 0, 256, 2, 0.0)
    i = IQLConfig()
    assert (i.expectile, i.beta, i.max_weight, i.gamma, i.tau, i.reward_scale) == (0.7, 3.0, 100.0, 0.99, 5e-3, "act")
    c = CQLConfig()
    assert (c.alpha, c.n_actions, c.temperature, c.gamma, c.tau, c.policy_lr_scale, c.reward_scale) == \
        (10.0, 10, 1.0, 0.99, 5e-3, 0.1, 1.0)
    # the lesson preset keeps them (it changes only the sequence models and the advantage module)
    lesson = preset("lesson")
    assert (lesson.mlp, lesson.iql, lesson.cql) == (m, i, c)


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
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.iql.beta = 1.0
    for cls in ALL_CLASSES + (RunConfig,):
        assert "seed" not in {f.name for f in dataclasses.fields(cls)}, cls.__name__


# ----------------------------------------------------------------------------- override

def test_override_changes_only_what_it_names():
    base = preset("lesson")
    cfg = base.override({"train": {"steps": 5}, "gae": {"lam": 0.3}, "model": {"ablation": "c"}})
    assert cfg.train.steps == 5 and cfg.gae.lam == 0.3 and cfg.model.ablation == "c"
    assert cfg.train.lr == base.train.lr and cfg.value == base.value and cfg.preset == "lesson"
    assert base.train.steps == 20_000  # the preset itself is untouched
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
    cfg = preset("lesson").override({"train": {"steps": 7}, "iql": {"beta": 1.5}, "mlp": {"hidden": 32}})
    d = cfg.to_dict()
    assert d["train"]["steps"] == 7 and d["preset"] == "lesson" and d["model"]["embed_dim"] == 64
    assert d["iql"]["beta"] == 1.5 and d["mlp"]["hidden"] == 32 and d["cql"]["alpha"] == 10.0
    back = RunConfig(preset=d["preset"], value=ValueConfig(**d["value"]), gae=GAEConfig(**d["gae"]),
                     predictor=PredictorConfig(**d["predictor"]), model=MDIConfig(**d["model"]),
                     mlp=MLPConfig(**d["mlp"]), iql=IQLConfig(**d["iql"]), cql=CQLConfig(**d["cql"]),
                     train=TrainConfig(**d["train"]))
    assert back == cfg and RunConfig.from_dict(d) == cfg
    assert RunConfig.from_dict(d) != preset("lesson")  # the changes survive


@pytest.mark.parametrize("name", ["lesson", "paper"])
@pytest.mark.parametrize("algo", (None,) + ALGOS)
def test_from_dict_inverts_to_dict_for_every_preset_and_algo(name, algo):
    cfg = preset(name, algo)
    back = RunConfig.from_dict(cfg.to_dict())
    assert back == cfg and type(back.train.betas) is tuple
    # what a JSON file or a checkpoint gives back (lists for tuples) reads the same
    assert RunConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_from_dict_missing_sections_are_the_defaults():
    assert RunConfig.from_dict({"preset": "lesson"}) == RunConfig(preset="lesson")
    partial = RunConfig.from_dict({"train": {"steps": 5}})
    assert partial.train.steps == 5 and partial.preset == "paper" and partial.iql == IQLConfig()
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        RunConfig.from_dict({"train": {"steps": 0}})  # validated like any other config


# ----------------------------------------------------------------------------- the algorithms' recipes

@pytest.mark.parametrize("algo", ["bc", "rvs", "iql", "cql"])
def test_mlp_recipes_at_lesson(algo):
    cfg, base = preset("lesson", algo), preset("lesson")
    t = cfg.train
    assert (t.batch_size, t.lr, t.warmup_steps, t.weight_decay, t.grad_clip) == (256, 3e-4, 0, 0.0, None)
    assert (base.train.batch_size, base.train.grad_clip) == (64, 0.25)  # the preset itself is untouched
    # only the training loop changes at lesson: the same steps, sizes and everything else
    assert t.steps == base.train.steps and t.checkpoint_every == base.train.checkpoint_every
    assert cfg.override({}) == cfg and cfg.mlp == base.mlp and cfg.model == base.model
    assert cfg.value == base.value and cfg.preset == "lesson"


@pytest.mark.parametrize("algo", ["bc", "iql", "cql"])
def test_mlp_recipes_at_paper(algo):
    t = preset("paper", algo).train
    assert (t.batch_size, t.lr, t.warmup_steps, t.grad_clip, t.steps) == (256, 3e-4, 0, None, 1_000_000)
    assert preset("paper", algo).mlp == MLPConfig()


def test_rvs_recipe_at_paper():
    cfg = preset("paper", "rvs")
    assert cfg.mlp.hidden == 1024 and cfg.mlp.n_layers == 2
    t = cfg.train
    assert (t.batch_size, t.lr, t.warmup_steps, t.grad_clip) == (16384, 1e-3, 0, None)


def test_dt_recipe():
    paper, lesson = preset("paper", "dt"), preset("lesson", "dt")
    assert (paper.model.n_layers, paper.model.n_heads, paper.model.embed_dim) == (3, 1, 128)
    # the paper's optimiser, precision by the CPU, DT's 100k updates
    assert paper.train == replace(preset("paper").train, steps=100_000, bf16="auto")
    # at lesson: the preset's size (algorithms compare at one scale), precision by the CPU
    assert lesson == preset("lesson").override({"train": {"bf16": "auto"}})
    assert (lesson.model.embed_dim, lesson.model.n_layers, lesson.model.n_heads) == (64, 1, 2)


@pytest.mark.parametrize("algo", ["cgm", "cgm-noae", "act"])
def test_the_other_sequence_models_get_the_preset_with_the_precision_chosen_by_the_cpu(algo):
    for name in ("lesson", "paper"):
        assert preset(name, algo) == preset(name).override({"train": {"bf16": "auto"}})
        assert preset(name).train.bf16 is False  # the preset itself (notebooks) stays fp32


@pytest.mark.parametrize("algo", ["bc", "rvs", "iql", "cql"])
def test_the_mlp_agents_train_in_fp32(algo):
    assert preset("lesson", algo).train.bf16 is False and preset("paper", algo).train.bf16 is False


@pytest.mark.parametrize("bad", [1, 0, "yes", "bf16", None, 1.0])
def test_a_precision_other_than_true_false_or_auto_is_refused(bad):
    with pytest.raises(ValueError, match="bf16 must be true .* false .* or 'auto'"):
        TrainConfig(bf16=bad)
    for good in (True, False, "auto"):
        assert TrainConfig(bf16=good).bf16 == good


def test_an_unknown_algorithm_is_refused_by_preset():
    with pytest.raises(ValueError, match="algo must be one of 'cgm', .*'cql', got 'ppo'"):
        preset("lesson", "ppo")


def test_the_recipes_name_every_registered_algorithm():
    from cgm_lite.agents.registry import ALGOS
    assert set(RECIPES) == set(ALGOS)


def test_from_dict_refuses_a_field_of_another_version():
    d = preset("lesson").to_dict()
    d["train"]["momentum"] = 0.9
    with pytest.raises(ValueError, match="do not fit this version of cgm_lite"):
        RunConfig.from_dict(d)


def test_recipes_are_valid_overrides():
    assert {a for a, r in RECIPES.items() if r} == set(RECIPES)  # every algorithm has a recipe
    assert MLP_TRAIN == {"batch_size": 256, "lr": 3e-4, "warmup_steps": 0, "weight_decay": 0.0,
                         "grad_clip": None}
    for algo, by_preset in RECIPES.items():
        assert set(by_preset) <= {"lesson", "paper"}, algo
        for name, changes in by_preset.items():
            assert set(changes) <= set(STAGES), (algo, name)
    with pytest.raises(ValueError, match="preset must be one of"):
        preset("huge", "bc")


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
    (lambda: TrainConfig(grad_clip=0.0), r"grad_clip must be a number > 0.0 \(or None\)"),
    (lambda: MLPConfig(hidden=0), "hidden must be a positive integer"),
    (lambda: MLPConfig(n_layers=2.0), "n_layers must be a positive integer"),
    (lambda: MLPConfig(obs_dim=-1), "obs_dim must be a non-negative integer"),
    (lambda: MLPConfig(dropout=-0.1), "dropout"),
    (lambda: IQLConfig(expectile=0.0), "expectile"),
    (lambda: IQLConfig(beta=-0.5), "beta must be a number >= 0.0"),
    (lambda: IQLConfig(max_weight=0.0), "max_weight must be a number > 0.0"),
    (lambda: IQLConfig(reward_scale=-1.0), r"reward_scale must be a number > 0.0 \(or 'act'\)"),
    (lambda: CQLConfig(alpha=-1.0), "alpha must be a number >= 0.0"),
    (lambda: CQLConfig(n_actions=0), "n_actions must be a positive integer"),
    (lambda: CQLConfig(temperature=0.0), "temperature"),
    (lambda: CQLConfig(gamma=0.0), "gamma"),
    (lambda: CQLConfig(policy_lr_scale=0.0), "policy_lr_scale"),
    (lambda: CQLConfig(reward_scale="d4rl"), r"reward_scale must be a number > 0.0 \(or 'act'\)"),
])
def test_configs_reject_bad_values(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_good_edge_values_are_accepted():
    assert ValueConfig(reward_scale=2).reward_scale == 2 and ValueConfig(gamma=1.0).gamma == 1.0
    assert GAEConfig(lam=1.0).lam == 1.0 and MDIConfig(dropout=0.0).dropout == 0.0
    assert TrainConfig(warmup_steps=0).warmup_steps == 0 and TrainConfig(grad_clip=None).grad_clip is None
    assert IQLConfig(beta=0.0).beta == 0.0 and CQLConfig(alpha=0.0).alpha == 0.0
    assert IQLConfig(tau=1.0).tau == 1.0 and CQLConfig(reward_scale="act").reward_scale == "act"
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


def test_mlp_sized():
    base = preset("lesson").mlp
    cfg = base.sized(11, 3)
    assert (cfg.obs_dim, cfg.act_dim, cfg.hidden) == (11, 3, 256) and (base.obs_dim, base.act_dim) == (0, 0)
    assert base.sized(5, 2, hidden=8).hidden == 8 and cfg.to_dict()["obs_dim"] == 11
    with pytest.raises(ValueError, match="act_dim must be a non-negative integer"):
        base.sized(5, -2)
    with pytest.raises(TypeError):
        base.sized(5, 2, widht=3)


@pytest.mark.parametrize("cls, section, kind", [
    (BCPolicy, "mlp", MLPConfig), (RvSPolicy, "mlp", MLPConfig), (IQL, "mlp", MLPConfig), (CQL, "mlp", MLPConfig),
    (CGM, "model", MDIConfig), (DecisionTransformer, "model", MDIConfig)])
def test_a_network_from_an_unsized_config_says_to_call_sized(cls, section, kind):
    with pytest.raises(ValueError, match=r"obs_dim=0, act_dim=0: give the data's sizes with "
                                         r"cfg.sized\(obs_dim, act_dim\)"):
        cls(getattr(preset("lesson"), section))
    with pytest.raises(ValueError, match="obs_dim=4, act_dim=0: give the data's sizes"):
        cls(kind(obs_dim=4))
    other = MDIConfig(obs_dim=4, act_dim=2) if kind is MLPConfig else MLPConfig(obs_dim=4, act_dim=2)
    with pytest.raises(ValueError, match=f"cfg must be an {kind.__name__}, got {type(other).__name__}"):
        cls(other)
