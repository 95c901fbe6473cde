"""The one registry of algorithms: conditioning, batches and settings section per algorithm, and the models
``build_model`` makes from a RunConfig and the data's sizes."""
import pytest
import torch

from cgm_lite.agents.bc import BCPolicy
from cgm_lite.agents.cql import CQL
from cgm_lite.agents.dt import DecisionTransformer
from cgm_lite.agents.iql import IQL
from cgm_lite.agents.registry import ALGOS, RTG_SCALE, Algo, algo_spec, build_model
from cgm_lite.agents.rvs import RvSPolicy
from cgm_lite.config import CQLConfig, IQLConfig, MDIConfig, MLPConfig, preset
from cgm_lite.mdi.cgm import CGM

pytestmark = pytest.mark.usefixtures("one_thread")

OBS, ACT = 6, 2
# a preset's settings made small (unsized, as a preset's are)
TINY = preset("lesson").override({"model": {"embed_dim": 8, "n_layers": 1, "context": 4, "conv_window": 2},
                                  "mlp": {"hidden": 12},
                                  "iql": {"expectile": 0.8}, "cql": {"alpha": 3.0}})
SEQUENCE = ("cgm", "cgm-noae", "dt", "act")
MLPS = ("bc", "rvs", "iql", "cql")


def test_the_eight_algorithms():
    assert list(ALGOS) == ["cgm", "cgm-noae", "dt", "act", "bc", "rvs", "iql", "cql"]
    assert all(isinstance(a, Algo) and a.description for a in ALGOS.values())
    assert RTG_SCALE == 1000.0


@pytest.mark.parametrize("algo, conditioning, batches, section", [
    ("cgm", "advantage", "windows", None),
    ("cgm-noae", "rtg", "windows", None),
    ("dt", "rtg", "windows", None),
    ("act", "advantage", "windows", None),
    ("bc", "none", "transitions", None),
    ("rvs", "avg-rtg", "transitions", None),
    ("iql", "none", "transitions", "iql"),
    ("cql", "none", "transitions", "cql"),
])
def test_spec_fields(algo, conditioning, batches, section):
    spec = algo_spec(algo)
    assert (spec.conditioning, spec.batches, spec.section) == (conditioning, batches, section)
    if section is not None:  # the section exists in a RunConfig and holds the reward scale
        assert hasattr(getattr(TINY, section), "reward_scale")


@pytest.mark.parametrize("algo, model_cls, conditioning, cond_scale", [
    ("cgm", CGM, "advantage", 1.0),
    ("cgm-noae", CGM, "rtg", RTG_SCALE),
    ("dt", DecisionTransformer, "rtg", RTG_SCALE),
    ("act", DecisionTransformer, "advantage", 1.0),
])
def test_build_sequence_models(algo, model_cls, conditioning, cond_scale):
    torch.manual_seed(0)
    model = build_model(algo, TINY, OBS, ACT)
    assert type(model) is model_cls
    cfg = model.cfg
    assert isinstance(cfg, MDIConfig) and (cfg.obs_dim, cfg.act_dim) == (OBS, ACT)
    assert (cfg.conditioning, cfg.cond_scale) == (conditioning, cond_scale)
    assert (cfg.embed_dim, cfg.n_layers, cfg.context, cfg.conv_window) == (8, 1, 4, 2)  # the preset's sizes
    B, K = 2, cfg.context
    g = torch.Generator().manual_seed(0)
    out = model(torch.randn(B, K, OBS, generator=g), torch.zeros(B, K, ACT), torch.zeros(B, K),
                torch.ones(B, K, dtype=torch.bool), torch.arange(K).repeat(B, 1))
    assert out.shape == (B, K, ACT) and (out.abs() <= 1).all()


@pytest.mark.parametrize("algo, model_cls", [("bc", BCPolicy), ("rvs", RvSPolicy), ("iql", IQL), ("cql", CQL)])
def test_build_mlp_agents(algo, model_cls):
    torch.manual_seed(0)
    model = build_model(algo, TINY, OBS, ACT)
    assert type(model) is model_cls
    assert model.cfg == MLPConfig(hidden=12).sized(OBS, ACT) and model.cfg != TINY.mlp  # sized for the data
    if algo == "iql":
        assert model.iql == IQLConfig(expectile=0.8)
    if algo == "cql":
        assert model.cql == CQLConfig(alpha=3.0)
    g = torch.Generator().manual_seed(0)
    a = model.act(torch.randn(3, OBS, generator=g), torch.ones(3))
    assert a.shape == (3, ACT) and (a.abs() <= 1).all()


def test_the_preset_recipe_reaches_the_model():
    """dt at paper: 3 layers, 1 head (its recipe); cgm keeps the preset's 2 x 2; MLP sizes at paper for RvS."""
    dt = build_model("dt", preset("paper", "dt"), 11, 3)
    assert (dt.cfg.n_layers, dt.cfg.n_heads, dt.cfg.embed_dim) == (3, 1, 128)
    cgm = build_model("cgm", preset("paper", "cgm"), 11, 3)
    assert (cgm.cfg.n_layers, cgm.cfg.n_heads) == (2, 2)
    assert build_model("rvs", preset("paper", "rvs"), 11, 3).cfg.hidden == 1024
    assert build_model("bc", preset("paper", "bc"), 11, 3).cfg.hidden == 256


def test_unknown_algo_lists_the_valid_names():
    msg = "algo must be one of 'cgm', 'cgm-noae', 'dt', 'act', 'bc', 'rvs', 'iql', 'cql', got 'ppo'"
    for call in (lambda: algo_spec("ppo"), lambda: build_model("ppo", TINY, OBS, ACT)):
        with pytest.raises(ValueError) as e:
            call()
        assert str(e.value) == msg


@pytest.mark.parametrize("algo", SEQUENCE + MLPS)
def test_build_model_needs_the_data_sizes(algo):
    with pytest.raises(ValueError, match=r"sized\(obs_dim, act_dim\)"):
        build_model(algo, TINY, 0, ACT)
