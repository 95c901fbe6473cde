"""The baselines: Decision Transformer (windows) and behaviour cloning (an MLP on transitions)."""
import numpy as np
import pytest
import torch

from cgm_lite.agents.bc import BCPolicy
from cgm_lite.config import check_sized
from cgm_lite.agents.dt import DecisionTransformer
from cgm_lite.config import MDIConfig, MLPConfig
from cgm_lite.data.transitions import TransitionSampler
from cgm_lite.mdi.windows import WindowBatch
from tests.toys import mlp_cfg, run_updates, state_dicts_equal, toy_dataset, transition_batch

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


def test_dt_training_step_lowers_the_loss():
    """A few Adam steps on one fixed batch reduce Eq. 16."""
    x = inputs(B=4)
    batch = WindowBatch(states=x["states"], actions=torch.tanh(x["actions"]), cond=x["cond"],
                        mask=torch.ones(4, K, dtype=torch.bool), timesteps=x["timesteps"],
                        index=torch.zeros(4, K, dtype=torch.long))
    torch.manual_seed(3)
    model = DecisionTransformer(cfg(dropout=0.0))
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = model.loss(batch).item()
    for _ in range(15):
        opt.zero_grad()
        model.loss(batch).backward()
        opt.step()
    assert model.loss(batch).item() < 0.5 * first


# ----------------------------------------------------------------------------- behaviour cloning

def test_bc_shapes_structure_and_act():
    torch.manual_seed(2)
    bc = BCPolicy(mlp_cfg(hidden=32, n_layers=3, obs_dim=OBS, act_dim=ACT))
    linears = [m for m in bc.net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(OBS, 32), (32, 32), (32, 32), (32, ACT)]
    assert isinstance(bc.net[-1], torch.nn.Tanh)
    s = torch.randn(7, OBS)
    out = bc(s)
    assert out.shape == (7, ACT) and (out.abs() < 1).all()
    assert bc(torch.randn(2, 3, OBS)).shape == (2, 3, ACT)
    # act ignores the conditioning: any cond gives pi(s)
    assert torch.equal(bc.act(s, torch.full((7,), 5.0)), out) and torch.equal(bc.act(s), out)


def test_bc_forward_and_loss_by_hand():
    """pi(s) = tanh(W2 relu(W1 s + b1) + b2) with numpy, and the loss = mean of (pi(s) - a)^2."""
    torch.manual_seed(4)
    bc = BCPolicy(mlp_cfg(hidden=6, n_layers=1, obs_dim=OBS, act_dim=ACT))
    batch = transition_batch(5, OBS, ACT)
    W1, b1 = bc.net[0].weight.detach().numpy(), bc.net[0].bias.detach().numpy()
    W2, b2 = bc.net[2].weight.detach().numpy(), bc.net[2].bias.detach().numpy()
    s, a = batch.states.numpy(), batch.actions.numpy()
    pi = np.tanh(np.maximum(s @ W1.T + b1, 0) @ W2.T + b2)
    np.testing.assert_allclose(bc(batch.states).detach().numpy(), pi, rtol=1e-12, atol=1e-12)
    assert bc.loss(batch).item() == pytest.approx(np.mean((pi - a) ** 2), rel=1e-12)


def test_bc_bad_input():
    bc = BCPolicy(mlp_cfg(obs_dim=OBS, act_dim=ACT))
    with pytest.raises(ValueError, match=r"states must be a tensor \(\.\.\., obs_dim=4\)"):
        bc(torch.zeros(2, OBS + 1))
    with pytest.raises(ValueError, match="states must be a tensor"):
        bc(np.zeros((2, OBS)))
    with pytest.raises(ValueError, match="cfg must be an MLPConfig, got MDIConfig"):
        BCPolicy(cfg())
    with pytest.raises(ValueError, match=r"obs_dim=0, act_dim=0: give the data's sizes with cfg.sized"):
        BCPolicy(MLPConfig())
    with pytest.raises(ValueError, match="obs_dim=4, act_dim=0"):
        check_sized(MLPConfig(obs_dim=4), MLPConfig)
    with pytest.raises(ValueError, match="hidden must be a positive integer"):
        MLPConfig(hidden=0)
    with pytest.raises(ValueError, match="n_layers must be a positive integer"):
        MLPConfig(n_layers=0)
    with pytest.raises(ValueError, match=r"dropout must be a number in \[0.0, 1.0\)"):
        MLPConfig(dropout=1.0)


def _bc_run(seed, steps=5, ds=None):
    torch.manual_seed(seed)
    bc = BCPolicy(mlp_cfg(obs_dim=5, act_dim=2)).float()  # the sampler's float32
    return run_updates(bc, TransitionSampler(ds if ds is not None else toy_dataset(200), seed=seed), steps)


def test_bc_is_deterministic_under_a_seed():
    ds = toy_dataset(200)
    assert state_dicts_equal(_bc_run(0, ds=ds), _bc_run(0, ds=ds))
    assert not state_dicts_equal(_bc_run(0, ds=ds), _bc_run(1, ds=ds))


def test_bc_updates_lower_the_loss_on_a_fixed_batch():
    torch.manual_seed(3)
    bc = BCPolicy(mlp_cfg(hidden=32, obs_dim=OBS, act_dim=ACT))
    batch = transition_batch(16, OBS, ACT)
    first = bc.loss(batch).item()
    run_updates(bc, batch, 30, lr=3e-3, weight_decay=0.0)
    assert bc.loss(batch).item() < 0.3 * first
