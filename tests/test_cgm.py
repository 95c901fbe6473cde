import numpy as np
import pytest
import torch

from cgm_lite.config import ABLATIONS, MDIConfig, preset
from cgm_lite.mdi.cgm import CGM, VARIANTS as VARIANT_TABLE, action_loss, count_parameters
from cgm_lite.mdi.windows import WindowBatch

OBS, ACT, K = 5, 2, 8
VARIANTS = [None, "a", "b", "c", "d", "e", "f"]


pytestmark = pytest.mark.usefixtures("float64")


def small(**kw):
    kw = {"embed_dim": 16, "n_layers": 2, "n_heads": 2, "context": K, "conv_window": 3, **kw}
    return MDIConfig(obs_dim=OBS, act_dim=ACT, **kw)


def inputs(B=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    return dict(states=torch.randn(B, K, OBS, generator=g),
                actions=torch.rand(B, K, ACT, generator=g) * 2 - 1,
                cond=torch.randn(B, K, generator=g), mask=None, timesteps=torch.arange(K).repeat(B, 1) + 3)


def test_action_loss_known_values_and_mask():
    pred = torch.zeros(1, 3, 2)
    target = torch.tensor([[[1.0, 1.0], [2.0, 0.0], [3.0, 3.0]]])
    assert action_loss(pred, target).item() == pytest.approx((1 + 2 + 9) / 3)
    mask = torch.tensor([[False, True, True]])
    assert action_loss(pred, target, mask).item() == pytest.approx((2 + 9) / 2)
    with pytest.raises(ValueError, match="same shape"):
        action_loss(pred, target[:, :2])
    with pytest.raises(ValueError, match="no real token"):
        action_loss(pred, target, torch.zeros(1, 3, dtype=torch.bool))


@pytest.mark.parametrize("ablation", VARIANTS)
def test_every_variant_is_causal_by_perturbation(ablation):
    torch.manual_seed(0)
    model = CGM(small(ablation=ablation)).eval()
    x = inputs()
    y0 = model(**x)
    assert y0.shape == (2, K, ACT)
    for t in range(K):
        for name in ("states", "actions", "cond"):
            x2 = dict(x)
            x2[name] = x[name].clone()
            x2[name][:, t] += torch.randn_like(x2[name][:, t])
            changed = (model(**x2) - y0).abs().amax(dim=(0, 2)) > 1e-12
            # a_t must not reach the prediction at t; s_t and AE_t may
            first_allowed = t + 1 if name == "actions" else t
            assert not changed[:first_allowed].any(), f"{name}[{t}] leaked into an earlier prediction"
            if name != "actions":
                assert changed[t], f"{name}[{t}] must matter for the prediction at {t}"
            elif ablation != "e" and t + 1 < K:   # (e) has no path from actions to the state stream
                assert changed[t + 1], f"a_{t} must matter for the prediction at {t + 1}"


@pytest.mark.parametrize("ablation", VARIANTS)
def test_every_variant_runs_forward_and_backward_with_padding(ablation):
    torch.manual_seed(1)
    model = CGM(small(ablation=ablation, dropout=0.1))
    x = inputs(B=3)
    mask = torch.ones(3, K, dtype=torch.bool)
    mask[0, :5] = False
    batch = WindowBatch(states=x["states"], actions=x["actions"], cond=x["cond"], mask=mask,
                        timesteps=x["timesteps"], index=torch.zeros(3, K, dtype=torch.long))
    loss = model.loss(batch)
    loss.backward()
    assert torch.isfinite(loss)
    no_grad = {n for n, p in model.named_parameters() if p.grad is None}
    # only what serves H_bar^A alone may stay untouched by the action loss (pre-training trains it)
    action_only = ("mask_token", "ln_a.", "inter.1.q_a.", "inter.1.out_a.", "inter.1.ln2_a.",
                   "inter.1.ffn_a.")
    if ablation == "e":
        action_only += ("embed_a.", "intra_a.")
    assert all(n.startswith(action_only) for n in no_grad), sorted(no_grad)
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert all(torch.isfinite(g).all() for g in grads) and any(g.abs().sum() > 0 for g in grads)


@pytest.mark.parametrize("ablation", VARIANTS)
def test_left_padding_equals_the_short_window(ablation):
    """Padded slots change nothing; a padded window predicts what the unpadded short window does."""
    torch.manual_seed(2)
    model = CGM(small(ablation=ablation)).eval()
    x = inputs(B=1)
    mask = torch.ones(1, K, dtype=torch.bool)
    mask[:, :3] = False
    y = model(**{**x, "mask": mask})
    junk = {k: v.clone() for k, v in x.items() if v is not None}
    for k in ("states", "actions", "cond"):
        junk[k][:, :3] = 40.0 * torch.randn_like(junk[k][:, :3])
    y_junk = model(**junk, mask=mask)
    short = {k: v[:, 3:] for k, v in x.items() if v is not None}
    y_short = model(**short)
    np.testing.assert_allclose(y_junk[:, 3:].detach().numpy(), y[:, 3:].detach().numpy(), atol=1e-10)
    np.testing.assert_allclose(y_short.detach().numpy(), y[:, 3:].detach().numpy(), atol=1e-10)
    assert torch.isfinite(y).all()


def test_determinism_under_a_seed():
    outs = []
    for _ in range(2):
        torch.manual_seed(7)
        model = CGM(small(dropout=0.1))          # train mode: dropout draws from the seeded generator
        outs.append(model(**inputs()))
    assert torch.equal(outs[0], outs[1])
    torch.manual_seed(8)
    assert not torch.equal(CGM(small())(**inputs()), outs[0])


def test_no_ae_conditioning_divides_by_scale():
    torch.manual_seed(3)
    a = CGM(small(conditioning="rtg", cond_scale=1000.0)).eval()
    b = CGM(small()).eval()
    b.load_state_dict(a.state_dict())
    x = inputs()
    np.testing.assert_allclose(a(**{**x, "cond": x["cond"] * 1000.0}).detach().numpy(),
                               b(**x).detach().numpy(), atol=1e-10)


def test_bad_inputs_name_the_argument():
    model = CGM(small())
    x = inputs()
    for key, bad, msg in [("states", torch.zeros(2, K, OBS + 1), "states"),
                          ("actions", torch.zeros(2, K, ACT + 1), "actions"),
                          ("cond", torch.zeros(2, K, 2), "cond"),
                          ("mask", torch.ones(2, K), "mask"),
                          ("timesteps", torch.zeros(2, K), "timesteps"),
                          ("cond", None, "cond")]:
        with pytest.raises(ValueError, match=msg):
            model(**{**x, key: bad})
    too_long = {k: torch.cat([v, v], dim=1) if v is not None else None for k, v in x.items()}
    with pytest.raises(ValueError, match="window length"):
        model(**too_long)


def test_presets_and_config_validation():
    les, pap = preset("lesson").model.sized(11, 3), preset("paper").model.sized(11, 3)
    assert (les.embed_dim, les.n_layers, les.context) == (64, 1, 20)
    assert (pap.embed_dim, pap.n_layers, pap.n_heads, pap.dropout, pap.context) == (128, 2, 2, 0.1, 20)
    assert preset("paper").model.sized(11, 3, ablation="c").ablation == "c"
    assert count_parameters(CGM(pap)) > count_parameters(CGM(les))
    for kw, msg in [({"ablation": "z"}, "ablation"), ({"embed_dim": 30, "n_heads": 4}, "divisible"),
                    ({"conditioning": "reward"}, "conditioning"), ({"dropout": 1.0}, "dropout"),
                    ({"context": 0}, "context"), ({"embed_dim": 7, "n_heads": 1}, "even")]:
        with pytest.raises(ValueError, match=msg):
            MDIConfig(obs_dim=3, act_dim=1, **kw)
    with pytest.raises(ValueError, match="preset"):
        preset("huge")


def test_variant_table_covers_every_ablation():
    # the model's table of variants and the config's list of ablations name the same letters
    assert set(VARIANT_TABLE) == {None} | set(ABLATIONS) == set(VARIANTS)
    assert VARIANT_TABLE[None] == ("convformer", "dual", "mlp")
    assert VARIANT_TABLE["d"][0] is None and VARIANT_TABLE["e"][1] is None   # no ConvFormer / no dual
    assert VARIANT_TABLE["f"][2] == "transformer"
