"""The checkers of the method's exercises (notebooks 02-07): a right answer, written here by hand (loops,
not the library), passes; each likely mistake is named, one test per mistake; a blank answer says "not
written yet"; in a notebook the verdict is one line on stderr and nothing is raised."""
import copy

import numpy as np
import pytest
import torch

import cgm_lite  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)
from cgm_lite.advantage import value
from cgm_lite.agents.registry import build_model
from cgm_lite.config import preset
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.exercises import convformer as ex04
from cgm_lite.exercises import decoder_and_cgm as ex06
from cgm_lite.exercises import dual_attention as ex05
from cgm_lite.exercises import gae_relabelling as ex03
from cgm_lite.exercises import rollouts as ex07
from cgm_lite.exercises import value_fitting as ex02
from cgm_lite.exercises.answers import checker
from cgm_lite.experiments.rollout import Agent
from cgm_lite.mdi.dual_attention import sinusoidal_positions


def stub(*args):
    raise NotImplementedError()


# ----------------------------------------------------------------------------- the verdict


def test_a_checker_gives_one_line_on_stderr_and_raises_nothing(capsys):
    @checker
    def check_positive(x):
        if x <= 0:
            raise AssertionError("x must be positive")
        print("Correct: positive")
    assert check_positive(-1) is None
    out = capsys.readouterr()
    assert out.err == "✗ x must be positive\n" and out.out == ""
    check_positive(2)
    assert capsys.readouterr().out == "Correct: positive\n"
    with pytest.raises(AssertionError, match="x must be positive"):
        check_positive.strict(-1)


def test_a_blank_answer_is_not_written_yet_and_an_error_is_one_line(capsys):
    ex02.check_expectile_loss(stub)
    assert "expectile_loss is not written yet" in capsys.readouterr().err
    ex02.check_expectile_loss(lambda u, s: u.no_such_method())
    err = capsys.readouterr().err
    assert err.startswith("✗ expectile_loss raised AttributeError") and err.count("\n") == 1


# ----------------------------------------------------------------------------- 02


def expectile_by_hand(u, sigma):
    if isinstance(u, torch.Tensor):
        return torch.stack([(sigma if x >= 0 else 1 - sigma) * x * x for x in u.flatten()]).view(u.shape)
    return np.array([(sigma if x >= 0 else 1 - sigma) * x * x for x in np.ravel(u)]).reshape(np.shape(u))


def test_expectile_loss_checker_accepts_a_loop_and_names_each_mistake(capsys):
    ex02.check_expectile_loss.strict(expectile_by_hand)
    assert "Correct" in capsys.readouterr().out
    for fn, what in [(lambda u, s: abs((1 - s) - (u < 0) * 1.0) * u ** 2, "sides are swapped"),
                     (lambda u, s: abs(s - (u < 0) * 1.0) * abs(u), "quantile loss"),
                     (lambda u, s: (s - (u < 0) * 1.0) * u ** 2, "absolute value"),
                     (lambda u, s: (abs(s - (u < 0) * 1.0) * u ** 2).mean() + 0 * u, "every element"),
                     (lambda u, s: np.abs(s - (np.asarray(u) < 0)) * np.asarray(u) ** 2, "stay a tensor")]:
        with pytest.raises(AssertionError, match=what):
            ex02.check_expectile_loss.strict(fn)


def update_by_hand(model, target, opt, obs, r, obs2, term, gamma, sigma, tau, *, mistake=None):
    nxt = (model if mistake in ("online", "through") else target)(obs2)
    nxt = nxt if mistake == "through" else nxt.detach()
    keep = torch.ones_like(nxt) if mistake == "terminal" else torch.tensor([0.0 if t else 1.0 for t in term])
    y = r + gamma * keep * nxt
    u = y - model(obs)
    loss = sum((sigma if x >= 0 else 1 - sigma) * x * x for x in u) / len(u)
    if mistake != "zero_grad":
        opt.zero_grad()
    loss.backward()
    opt.step()
    with torch.no_grad():
        share = {"reversed": 1 - tau, "no_polyak": 0.0}.get(mistake, tau)
        for pt, p in zip(target.parameters(), model.parameters()):
            pt.copy_((1 - share) * pt + share * p)
    return loss.item() * (len(u) if mistake == "sum" else 1)


def test_value_update_checker_accepts_a_loop_and_names_each_mistake(capsys):
    ex02.check_value_update.strict(update_by_hand)
    assert "Correct" in capsys.readouterr().out
    for mistake, what in [("online", "target network V_target"), ("through", "no gradient"),
                          ("terminal", "no bootstrap after a terminal"), ("reversed", "reversed"),
                          ("no_polyak", "did not move"), ("zero_grad", "clear the gradients"),
                          ("sum", "not its sum")]:
        with pytest.raises(AssertionError, match=what):
            ex02.check_value_update.strict(lambda *a, m=mistake: update_by_hand(*a, mistake=m))


def test_value_update_is_one_step_of_fit_value():
    """The library's value_update (what the exercise is checked against) and fit_value's own loop, from
    the same weights on the same batch, end with the same weights."""
    from cgm_lite.config import ValueConfig
    from cgm_lite.data.dataset import OfflineDataset
    rng = np.random.default_rng(0)
    n = 64
    obs = rng.normal(size=(n, 3)).astype(np.float32)
    term = np.zeros(n, bool)
    term[::10] = True
    ds = OfflineDataset(obs, rng.normal(size=(n, 2)).astype(np.float32), rng.normal(size=n).astype(np.float32),
                        rng.normal(size=(n, 3)).astype(np.float32), term, np.zeros(n, bool))
    cfg = ValueConfig(steps=1, batch_size=16, lr=1e-2, tau=0.1, hidden=8, n_layers=2, weight_decay=0.0, reward_scale=1.0)
    fit = value.fit_value(ds, cfg, seed=3)
    torch.manual_seed(3)
    model = value.ValueNet(ObsNormalizer.from_dataset(ds), 8, 2, 1.0, cfg.gamma)
    target = copy.deepcopy(model).requires_grad_(False)
    idx = torch.from_numpy(np.random.default_rng(3).integers(0, n, cfg.batch_size))  # fit_expectile's first batch
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=0.0)
    T = lambda a: torch.from_numpy(a)[idx]  # noqa: E731
    value.value_update(model, target, opt, T(ds.observations), T(ds.rewards), T(ds.next_observations),
                       T(ds.terminals), cfg.gamma, cfg.sigma, cfg.tau)
    for a, b in zip(fit.model.parameters(), model.parameters()):
        torch.testing.assert_close(a, b)
    for a, b in zip(fit.target.parameters(), target.parameters()):
        torch.testing.assert_close(a, b)


# ----------------------------------------------------------------------------- 03


def gae_by_hand(r, v, nv, term, tout, gamma, lam, *, mistake=None):
    """Eq. 6 literally, episode by episode: the lambda-weighted mix of l-step advantages."""
    n, out, start = len(r), np.zeros(len(r)), 0
    ends = [t for t in range(n) if term[t] or tout[t] or t == n - 1]
    for end in ends:
        for t in range(start, end + 1):
            L = end + 1 - t
            last_v = 0.0 if term[end] and mistake != "terminal" else nv[end]
            if mistake == "timeout" and tout[end]:
                last_v = 0.0
            d = [-v[t] + sum(gamma ** i * r[t + i] for i in range(l)) + gamma ** l * (v[t + l] if t + l <= end else last_v)
                 for l in range(1, L + 1)]
            w = [(1 - lam) * lam ** (l - 1) for l in range(1, L)] + [lam ** (L - 1)]
            out[t] = np.dot(w, d)
        start = end + 1
    return out


def test_gae_checker_accepts_eq6_by_hand_and_names_each_mistake(capsys):
    ex03.check_gae.strict(gae_by_hand)
    assert "Correct" in capsys.readouterr().out

    def scan(r, v, nv, term, tout, gamma, lam, factor=None, boot=None, reset=True, add_v=False):
        keep = (~term) if boot is None else boot(term, tout)
        d = r + gamma * keep * nv - v
        out, run = np.zeros(len(r)), 0.0
        for t in range(len(r) - 1, -1, -1):
            end = reset and (term[t] or tout[t] or t == len(r) - 1)
            run = d[t] + (0.0 if end else (gamma * lam if factor is None else factor(gamma, lam)) * run)
            out[t] = run
        return out + (v if add_v else 0)
    for kw, what in [({"mistake": "terminal"}, "no V\\(s'\\)"), ({"mistake": "timeout"}, "not a fall")]:
        with pytest.raises(AssertionError, match=what):
            ex03.check_gae.strict(lambda *a, kw=kw: gae_by_hand(*a, **kw))
    for kw, what in [({"reset": False}, "restart the sum"), ({"factor": lambda g, l: l}, "not lam alone"),
                     ({"factor": lambda g, l: g}, "not gamma alone"), ({"add_v": True}, "subtract V")]:
        with pytest.raises(AssertionError, match=what):
            ex03.check_gae.strict(lambda *a, kw=kw: scan(*a, **kw))


def test_predictor_loss_checker_names_each_mistake(capsys):
    by_hand = lambda c, l, s: sum((s if x >= 0 else 1 - s) * x * x for x in (l - c)) / len(c)  # noqa: E731
    ex03.check_predictor_loss.strict(by_hand)
    assert "Correct" in capsys.readouterr().out
    for fn, what in [(lambda c, l, s: by_hand(l, c, s), "label minus prediction"),
                     (lambda c, l, s: by_hand(c, l, s) * len(c), "not the sum"),
                     (lambda c, l, s: ((l - c) ** 2).mean(), "mean squared error"),
                     (lambda c, l, s: float(by_hand(c, l, s).detach()), "carries the gradient")]:
        with pytest.raises(AssertionError, match=what):
            ex03.check_predictor_loss.strict(fn)


# ----------------------------------------------------------------------------- 04


def conv_by_hand(x, w, b, *, left=None, flip=False, bias=True):
    B, K, C = x.shape
    L = w.shape[1]
    left = L - 1 if left is None else left
    w = w.flip(-1) if flip else w
    y = torch.zeros(B, K, C)
    for i in range(K):
        for j in range(L):
            k = i + j - left
            if 0 <= k < K:
                y[:, i] += w[:, j] * x[:, k]
    return y + (b if bias else 0)


def test_causal_conv_checker_names_each_mistake(capsys):
    ex04.check_causal_conv.strict(conv_by_hand)
    assert "Correct" in capsys.readouterr().out
    for kw, what in [({"left": 0}, "as printed"), ({"flip": True}, "read backwards"), ({"bias": False}, "add the bias")]:
        with pytest.raises(AssertionError, match=what):
            ex04.check_causal_conv.strict(lambda *a, kw=kw: conv_by_hand(*a, **kw))
    with pytest.raises(AssertionError, match="centred window"):  # only where L - 1 is at least 2
        ex04.check_causal_conv.strict(lambda x, w, b: conv_by_hand(x, w, b, left=(w.shape[1] - 1) // 2))


def block_by_hand(blk, X, mask, *, residual1=True, residual2=True, prenorm=True, relu=True, zero=True):
    h = blk.ln1(X) if prenorm else X
    for conv in blk.conv.convs:
        if zero and mask is not None:
            h = h * mask.unsqueeze(-1)
        h = conv_by_hand(h, conv.weight[:, 0], conv.bias)
        h = torch.relu(h) if relu else h
    Z1 = (X + h if residual1 else h) if prenorm else blk.ln1(X + h)
    out = blk.ffn(blk.ln2(Z1))
    return Z1 + out if residual2 else out


def test_convformer_block_checker_names_each_mistake(capsys):
    ex04.check_convformer_block.strict(block_by_hand)
    assert "Correct" in capsys.readouterr().out
    for kw, what in [({"residual1": False}, "conv block needs its residual"), ({"residual2": False}, "FFN needs"),
                     ({"prenorm": False}, "pre-norm"), ({"relu": False}, "ReLU"), ({"zero": False}, "zero the padded")]:
        with pytest.raises(AssertionError, match=what):
            ex04.check_convformer_block.strict(lambda *a, kw=kw: block_by_hand(*a, **kw))


# ----------------------------------------------------------------------------- 05


def interleave_by_hand(hs, ha):
    return torch.stack([t for n in range(hs.shape[1]) for t in (hs[:, n], ha[:, n])], dim=1)


def test_interleave_checker_names_each_mistake(capsys):
    ex05.check_interleave.strict(interleave_by_hand)
    assert "Correct" in capsys.readouterr().out
    with pytest.raises(AssertionError, match="all the states first"):
        ex05.check_interleave.strict(lambda s, a: torch.cat([s, a], 1))
    with pytest.raises(AssertionError, match="each state comes before its action"):
        ex05.check_interleave.strict(lambda s, a: interleave_by_hand(a, s))
    with pytest.raises(AssertionError, match="must have shape"):
        ex05.check_interleave.strict(lambda s, a: torch.cat([s, a], -1))


def dual_by_hand(blk, HS, HA, *, shared_q=False, swap=False, causal=True, scale=True, residual=True):
    """One query at a time, with the rule written as "key j (time j // 2, an action if odd) is visible"."""
    B, N, d = HS.shape
    H, dh = blk.n_heads, d // blk.n_heads
    ns, na = blk.ln_s(HS), blk.ln_a(HA)
    K_, V_ = blk.kv(interleave_by_hand(ns, na)).chunk(2, -1)

    def visible(t, action_query, j):
        if not causal:
            return True
        return j // 2 < t or (j // 2 == t and (j % 2 == 0 or action_query))

    def stream(q, action_query):
        out = torch.zeros(B, N, d)
        for t in range(N):
            keys = [j for j in range(2 * N) if visible(t, action_query, j)]
            for h in range(H):
                sl = slice(h * dh, (h + 1) * dh)
                scores = (q[:, t, sl].unsqueeze(1) * K_[:, keys, sl]).sum(-1) / (dh ** 0.5 if scale else 1)
                out[:, t, sl] = (scores.softmax(-1).unsqueeze(-1) * V_[:, keys, sl]).sum(1)
        return out
    xs = stream(blk.q_s(ns), swap)
    xa = stream((blk.q_s if shared_q else blk.q_a)(na), not swap)
    S = (HS if residual else 0) + blk.out_s(xs)
    A = (HA if residual else 0) + blk.out_a(xa)
    return S + blk.ffn_s(blk.ln2_s(S)), A + blk.ffn_a(blk.ln2_a(A))


def test_dual_block_checker_names_each_mistake(capsys):
    ex05.check_dual_block.strict(dual_by_hand)
    assert "Correct" in capsys.readouterr().out
    for kw, what in [({"shared_q": True}, "own query projection"), ({"swap": True}, "rules are swapped"),
                     ({"causal": False}, "without the causal rule"), ({"scale": False}, "sqrt\\(d_head\\)"),
                     ({"residual": False}, "keeps its residual")]:
        with pytest.raises(AssertionError, match=what):
            ex05.check_dual_block.strict(lambda *a, kw=kw: dual_by_hand(*a, **kw))


# ----------------------------------------------------------------------------- 06


def decoder_by_hand(dec, ae, hs, mask, *, pe=True, residual=True, ln=True, order="ae-first", pass_mask=True):
    K, d = ae.shape[1], hs.shape[2]
    bar = dec.embed(ae) + (sinusoidal_positions(torch.arange(K), d) if pe else 0)
    h = dec.conv(dec.ln(bar) if ln else bar, mask if pass_mask else None)
    hat = bar + h if residual else h
    return dec.mlp(torch.cat([hat, hs] if order == "ae-first" else [hs, hat], -1))


def test_decoder_checker_names_each_mistake(capsys):
    ex06.check_decoder.strict(decoder_by_hand)
    assert "Correct" in capsys.readouterr().out
    for kw, what in [({"pe": False}, "positions first"), ({"residual": False}, "keeps the residual"),
                     ({"ln": False}, "LayerNorm first"), ({"order": "hs-first"}, "concatenate AE_hat first"),
                     ({"pass_mask": False}, "pass the mask")]:
        with pytest.raises(AssertionError, match=what):
            ex06.check_decoder.strict(lambda *a, kw=kw: decoder_by_hand(*a, **kw))


def test_action_loss_checker_names_each_mistake(capsys):
    def by_hand(p, t, m):
        errs = [((p[b, k] - t[b, k]) ** 2).mean() for b in range(p.shape[0]) for k in range(p.shape[1]) if m[b, k]]
        return sum(errs) / len(errs)
    ex06.check_action_loss.strict(by_hand)
    assert "Correct" in capsys.readouterr().out
    for fn, what in [(lambda p, t, m: (((p - t) ** 2).sum(-1) * m).sum() / m.sum(), "over the action dimensions"),
                     (lambda p, t, m: ((p - t) ** 2).mean(), "leave them out"),
                     (lambda p, t, m: (((p - t) ** 2).mean(-1) * m).sum() / m.numel(), "REAL tokens"),
                     (lambda p, t, m: ((((p - t) ** 2).mean(-1) * m).sum(1) / m.sum(1)).mean(), "per-window means")]:
        with pytest.raises(AssertionError, match=what):
            ex06.check_action_loss.strict(fn)


# ----------------------------------------------------------------------------- 07


@pytest.fixture(scope="module")
def dt_agent():
    torch.manual_seed(0)
    model = build_model("dt", preset("lesson", "dt"), 11, 3).eval()
    return Agent("dt", model, ObsNormalizer.identity(11), 20, "Hopper-v5", target_return=3600.0)


def test_episode_loop_checker_compares_with_evaluate_and_names_mistakes(dt_agent, capsys):
    import gymnasium as gym

    from cgm_lite.experiments.rollout import act

    def by_hand(agent, seed, rtg="subtract"):
        env = gym.make(agent.env_id)
        obs, _ = env.reset(seed=seed)
        S, A, R = [obs], [], [agent.target_return]
        ret = 0.0
        while True:
            t = len(A)
            a = np.clip(act(agent, np.array([S + [S[-1]]], np.float32), np.array([A + [np.zeros(3)] * 2], np.float32),
                            np.array([R + [0.0]], np.float32), t)[0], -1, 1)
            obs, r, term, trunc, _ = env.step(a)
            A.append(a)
            S.append(obs)
            R.append({"subtract": R[-1] - r, "add": R[-1] + r, "frozen": R[-1]}[rtg])
            ret += r
            if term or trunc:
                return ret, len(A)
    ex07.check_episode_loop.strict(by_hand, {"dt": dt_agent})
    assert "Correct" in capsys.readouterr().out
    for rtg, what in [("add", "subtract the reward"), ("frozen", "follow the rewards")]:
        with pytest.raises(AssertionError, match=what):
            ex07.check_episode_loop.strict(lambda a, s, rtg=rtg: by_hand(a, s, rtg), {"dt": dt_agent})
    with pytest.raises(AssertionError, match="the pair"):
        ex07.check_episode_loop.strict(lambda a, s: 1.0, {"dt": dt_agent})
