import numpy as np
import pytest
import torch

from cgm_lite.agents.bc import BCPolicy
from cgm_lite.agents.dt import DecisionTransformer
from cgm_lite.config import MDIConfig
from cgm_lite.mdi.windows import WindowBatch

OBS, ACT, K = 4, 2, 6


pytestmark = pytest.mark.usefixtures("float64")


def cfg(**kw):
    return MDIConfig(obs_dim=OBS, act_dim=ACT, embed_dim=16, n_layers=2, context=K, **kw)


def inputs(B=2):
    g = torch.Generator().manual_seed(0)
    return dict(states=torch.randn(B, K, OBS, generator=g), actions=torch.randn(B, K, ACT, generator=g),
                cond=torch.randn(B, K, generator=g), timesteps=torch.arange(K).repeat(B, 1) + 10)


@pytest.mark.parametrize("conditioning", ["rtg", "advantage"])
def test_dt_is_causal_and_never_sees_a_t(conditioning):
    torch.manual_seed(0)
    dt = DecisionTransformer(cfg(conditioning=conditioning)).eval()
    x = inputs()
    y0 = dt(**x)
    assert y0.shape == (2, K, ACT) and (y0.abs() <= 1).all()
    for t in range(K):
        for name in ("states", "actions", "cond"):
            x2 = {**x, name: x[name].clone()}
            x2[name][:, t] += torch.randn_like(x2[name][:, t])
            changed = (dt(**x2) - y0).abs().amax(dim=(0, 2)) > 1e-12
            first = t + 1 if name == "actions" else t
            assert not changed[:first].any(), f"{name}[{t}] leaked"
            if name != "actions":
                assert changed[t]
            elif t + 1 < K:
                assert changed[t + 1]


def test_dt_padding_and_timestep_limit():
    torch.manual_seed(1)
    dt = DecisionTransformer(cfg(max_timestep=50)).eval()
    x = inputs(B=1)
    mask = torch.ones(1, K, dtype=torch.bool)
    mask[:, :2] = False
    y = dt(**x, mask=mask)
    junk = {k: v.clone() for k, v in x.items()}
    for k in ("states", "actions", "cond"):
        junk[k][:, :2] = 30.0
    np.testing.assert_allclose(dt(**junk, mask=mask)[:, 2:].detach().numpy(), y[:, 2:].detach().numpy(),
                               atol=1e-10)
    short = {k: v[:, 2:] for k, v in x.items()}
    np.testing.assert_allclose(dt(**short).detach().numpy(), y[:, 2:].detach().numpy(), atol=1e-10)
    with pytest.raises(ValueError, match="max_timestep"):
        dt(**{**x, "timesteps": x["timesteps"] + 100})
    with pytest.raises(ValueError, match="cond"):
        dt(**{**x, "cond": None})


def test_bc_shapes_loss_and_bad_input():
    torch.manual_seed(2)
    bc = BCPolicy(cfg(), hidden=32)
    x = inputs()
    assert bc(x["states"]).shape == (2, K, ACT)
    assert bc(x["states"][:, 0]).shape == (2, ACT)
    np.testing.assert_allclose(bc.eval()(x["states"])[:, 3].detach().numpy(),     # one step at a time
                               bc(x["states"][:, 3]).detach().numpy(), atol=1e-12)
    mask = torch.ones(2, K, dtype=torch.bool)
    mask[0, :3] = False
    batch = WindowBatch(states=x["states"], actions=x["actions"].clamp(-1, 1), cond=x["cond"], mask=mask,
                        timesteps=x["timesteps"], index=torch.zeros(2, K, dtype=torch.long))
    loss = bc.train().loss(batch)
    loss.backward()
    assert torch.isfinite(loss) and all(p.grad is not None for p in bc.parameters())
    with pytest.raises(ValueError, match="states"):
        bc(torch.zeros(2, OBS + 1))
    with pytest.raises(ValueError, match="hidden"):
        BCPolicy(cfg(), hidden=0)


def test_training_step_lowers_the_loss():
    """A few Adam steps on one fixed batch reduce Eq. 16 for both sequence baselines and BC."""
    x = inputs(B=4)
    batch = WindowBatch(states=x["states"], actions=torch.tanh(x["actions"]), cond=x["cond"],
                        mask=torch.ones(4, K, dtype=torch.bool), timesteps=x["timesteps"],
                        index=torch.zeros(4, K, dtype=torch.long))
    for cls in (DecisionTransformer, BCPolicy):
        torch.manual_seed(3)
        model = cls(cfg(dropout=0.0))
        opt = torch.optim.Adam(model.parameters(), lr=3e-3)
        first = model.loss(batch).item()
        for _ in range(15):
            opt.zero_grad()
            model.loss(batch).backward()
            opt.step()
        assert model.loss(batch).item() < 0.5 * first, cls.__name__
