import numpy as np
import pytest
import torch

from cgm_lite.agents.dt import DecisionTransformer
from cgm_lite.config import MDIConfig
from cgm_lite.mdi.cgm import CGM
from cgm_lite.mdi.pretrain import (PretrainHeads, encoder_parameters, forward_dynamics_loss,
                                   inverse_dynamics_loss, mask_count, masked_hindsight_loss, pretrain_losses,
                                   random_action_mask)
from cgm_lite.mdi.windows import WindowBatch

OBS, ACT, K = 4, 2, 6


pytestmark = pytest.mark.usefixtures("float64")


def setup(seed=0, B=4, **kw):
    torch.manual_seed(seed)
    cfg = MDIConfig(obs_dim=OBS, act_dim=ACT, embed_dim=16, n_layers=1, context=K, conv_window=3,
                            dropout=0.0, **kw)
    g = torch.Generator().manual_seed(seed)
    mask = torch.ones(B, K, dtype=torch.bool)
    mask[0, :2] = False
    m = mask.unsqueeze(-1)
    batch = WindowBatch(states=torch.randn(B, K, OBS, generator=g) * m,
                        actions=torch.tanh(torch.randn(B, K, ACT, generator=g)) * m,
                        cond=torch.randn(B, K, generator=g) * mask, mask=mask,
                        timesteps=torch.arange(K).repeat(B, 1), index=torch.zeros(B, K, dtype=torch.long))
    model = CGM(cfg)
    return model, PretrainHeads(cfg), batch


@pytest.mark.parametrize("objective", ["fd", "id", "mhc"])
def test_each_objective_trains_the_encoder_not_the_decoder(objective):
    model, heads, batch = setup()
    loss = {"fd": lambda: forward_dynamics_loss(model, heads, batch),
            "id": lambda: inverse_dynamics_loss(model, heads, batch),
            "mhc": lambda: masked_hindsight_loss(model, heads, batch, k=2)}[objective]()
    assert loss.dim() == 0 and torch.isfinite(loss)
    loss.backward()
    assert all(p.grad is None for p in model.decoder.parameters())
    assert model.embed_s.weight.grad is not None and model.embed_s.weight.grad.abs().sum() > 0
    if objective == "fd":
        assert 0.0 <= loss.item() <= 4.0                       # 2 - 2 cos
    if objective in ("id", "mhc"):
        assert model.mask_token.grad is not None               # hidden actions use the mask token


def test_hidden_actions_carry_no_information():
    model, _, batch = setup()
    model.eval()
    hide = torch.ones(4, K, dtype=torch.bool)
    other = batch.actions + torch.randn_like(batch.actions)
    hs1, ha1 = model.encode(batch.states, batch.actions, batch.mask, batch.timesteps, hide_actions=hide)
    hs2, ha2 = model.encode(batch.states, other, batch.mask, batch.timesteps, hide_actions=hide)
    np.testing.assert_allclose(hs1.detach().numpy(), hs2.detach().numpy(), atol=1e-12)
    np.testing.assert_allclose(ha1.detach().numpy(), ha2.detach().numpy(), atol=1e-12)


def test_masked_hindsight_sees_the_future_but_not_the_masked_actions():
    model, _, batch = setup()
    model.eval()
    hide = random_action_mask(batch.mask, 2, torch.Generator().manual_seed(0))
    def run(s, a):
        return model.encode(s, a, batch.mask, batch.timesteps, hide_actions=hide, causal=False)[1]
    base = run(batch.states, batch.actions)
    a2 = batch.actions.clone()
    a2[hide] += 1.0
    np.testing.assert_allclose(run(batch.states, a2).detach().numpy(), base.detach().numpy(), atol=1e-12)
    s2 = batch.states.clone()
    s2[:, -1] += torch.randn(4, OBS)
    assert (run(s2, batch.actions)[:, 2] - base[:, 2]).abs().max() > 1e-8   # hindsight: s_K reaches t=2


def test_random_action_mask_counts_and_seed():
    mask = torch.ones(3, 5, dtype=torch.bool)
    mask[0, :4] = False                                           # one real step only
    m = random_action_mask(mask, 3, torch.Generator().manual_seed(1))
    assert m.sum(1).tolist() == [1, 3, 3]
    assert not (m & ~mask).any()
    assert torch.equal(m, random_action_mask(mask, 3, torch.Generator().manual_seed(1)))
    with pytest.raises(ValueError, match="k must"):
        random_action_mask(mask, 0)


def test_mask_count_schedule():
    assert [mask_count(s, 100, 20) for s in (0, 50, 100, 500)] == [1, 10, 20, 20]
    with pytest.raises(ValueError, match="total_steps"):
        mask_count(0, 0, 20)


def test_total_is_the_mean_and_pretraining_lowers_it():
    model, heads, batch = setup(seed=1, B=4)
    g = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    out = pretrain_losses(model, heads, batch, k=2, generator=g())
    parts = [out[k] for k in ("forward_dynamics", "inverse_dynamics", "masked_hindsight")]
    assert out["total"].item() == pytest.approx(sum(p.item() for p in parts) / 3)
    opt = torch.optim.Adam(encoder_parameters(model) + list(heads.parameters()), lr=3e-3)
    first = out["total"].item()
    for _ in range(20):
        opt.zero_grad()
        pretrain_losses(model, heads, batch, k=2, generator=g())["total"].backward()
        opt.step()
    assert pretrain_losses(model, heads, batch, k=2, generator=g())["total"].item() < 0.5 * first


def test_encoder_parameters_and_coverage():
    model, heads, batch = setup()
    enc = encoder_parameters(model)
    assert {id(p) for p in enc}.isdisjoint({id(p) for p in model.decoder.parameters()})
    assert len(enc) + len(list(model.decoder.parameters())) == len(list(model.parameters()))
    # the action loss and the pre-training objectives together train every parameter of the model
    (model.loss(batch) + pretrain_losses(model, heads, batch, k=2)["total"]).backward()
    assert [n for n, p in model.named_parameters() if p.grad is None] == []


def test_bad_input():
    model, heads, batch = setup()
    dt = DecisionTransformer(model.cfg)
    with pytest.raises(ValueError, match="CGM"):
        forward_dynamics_loss(dt, heads, batch)
    short = WindowBatch(**{f: getattr(batch, f)[:, -1:] for f in
                           ("states", "actions", "cond", "mask", "timesteps", "index")})
    with pytest.raises(ValueError, match="at least 2"):
        inverse_dynamics_loss(model, heads, short)
