"""The one registry of algorithms: conditioning, scale and context per algorithm, and the models it builds."""
import pytest
import torch

from cgm_lite.agents.bc import BCPolicy
from cgm_lite.agents.dt import DecisionTransformer
from cgm_lite.agents.registry import ALGOS, RTG_SCALE, Algo, algo_spec, build_model, model_config
from cgm_lite.config import MDIConfig, preset
from cgm_lite.mdi.cgm import CGM

pytestmark = pytest.mark.usefixtures("one_thread")

OBS, ACT = 6, 2
TINY = MDIConfig(embed_dim=8, n_layers=1, context=4, conv_window=2)  # unsized, like a preset's


def test_the_four_algorithms():
    assert list(ALGOS) == ["cgm", "cgm-noae", "dt", "bc"]
    assert all(isinstance(a, Algo) and a.description for a in ALGOS.values())
    assert RTG_SCALE == 1000.0


@pytest.mark.parametrize("algo, model_cls, conditioning, cond_scale, context", [
    ("cgm", CGM, "advantage", 1.0, 4),
    ("cgm-noae", CGM, "rtg", RTG_SCALE, 4),
    ("dt", DecisionTransformer, "rtg", RTG_SCALE, 4),
    ("bc", BCPolicy, "none", 1.0, 1),
])
def test_model_config_and_build_model(algo, model_cls, conditioning, cond_scale, context):
    cfg = model_config(algo, TINY, OBS, ACT)
    assert (cfg.obs_dim, cfg.act_dim) == (OBS, ACT)
    assert (cfg.conditioning, cfg.cond_scale, cfg.context) == (conditioning, cond_scale, context)
    assert cfg.embed_dim == 8 and cfg.n_layers == 1       # the preset's sizes are kept
    assert algo_spec(algo).conditioning == conditioning and algo_spec(algo).model is model_cls
    torch.manual_seed(0)
    model = build_model(algo, cfg)
    assert type(model) is model_cls and model.cfg == cfg
    B = 2
    g = torch.Generator().manual_seed(0)
    states = torch.randn(B, cfg.context, OBS, generator=g)
    out = model(states, torch.zeros(B, cfg.context, ACT), torch.zeros(B, cfg.context),
                torch.ones(B, cfg.context, dtype=torch.bool), torch.arange(cfg.context).repeat(B, 1))
    assert out.shape == (B, cfg.context, ACT) and (out.abs() <= 1).all()


def test_model_config_from_the_presets():
    for name, width in (("lesson", 64), ("paper", 128)):
        cfg = model_config("cgm", preset(name).model, 11, 3)
        assert cfg.embed_dim == width and cfg.context == 20 and cfg.conditioning == "advantage"
    assert model_config("bc", preset("paper").model, 11, 3).context == 1
    # what an algorithm sets wins over the preset's value
    assert model_config("dt", TINY.sized(0, 0, cond_scale=5.0), OBS, ACT).cond_scale == RTG_SCALE


def test_unknown_algo_lists_the_valid_names():
    for call in (lambda: algo_spec("ppo"), lambda: model_config("ppo", TINY, OBS, ACT),
                 lambda: build_model("ppo", TINY.sized(OBS, ACT))):
        with pytest.raises(ValueError) as e:
            call()
        assert str(e.value) == "algo must be one of 'cgm', 'cgm-noae', 'dt', 'bc', got 'ppo'"


def test_build_model_needs_a_sized_config():
    with pytest.raises(ValueError, match=r"sized\(obs_dim, act_dim\)"):
        build_model("cgm", TINY)
