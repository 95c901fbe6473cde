"""The test-time loop: what each algorithm is fed at step t, batched = sequential, agents round-trip."""
import re

import numpy as np
import pytest
import torch

from cgm_lite.config import preset
from cgm_lite.data import load_dataset
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.experiments.pipeline import load_agent, train_agent
from cgm_lite.experiments.rollout import Agent, act, evaluate


class Recorder(torch.nn.Module):
    """A stand-in policy that records its inputs and returns a fixed action."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg, self.calls = cfg, []

    def forward(self, states, actions, cond, mask, timesteps):
        self.calls.append((states.clone(), actions.clone(), cond.clone(), mask.clone(), timesteps.clone()))
        return torch.full((states.shape[0], states.shape[1], self.cfg.act_dim), 0.1)


class ConstPredictor:
    def __init__(self):
        self.seen = []

    def predict(self, obs):
        self.seen.append(np.array(obs))
        return np.full(len(obs), 0.5)


class ActRecorder(torch.nn.Module):
    """A stand-in MLP agent: records what ``act(states, cond)`` is given, returns a fixed action."""

    def __init__(self, act_dim=3):
        super().__init__()
        self.act_dim, self.calls = act_dim, []

    def forward(self, *a):
        raise AssertionError("an MLP agent acts through act(states, cond), not forward")

    def act(self, states, cond):
        self.calls.append((states.clone(), cond.clone()))
        return torch.full((states.shape[0], self.act_dim), 0.1)


def agent(algo, **kw):
    cfg = preset("lesson").model.sized(11, 3, context=4)
    base = dict(normalizer=ObsNormalizer.identity(11), context=4, env_id="Hopper-v5")
    return Agent(algo, Recorder(cfg), **(base | kw))


def mlp_agent(algo, **kw):
    base = dict(normalizer=ObsNormalizer.identity(11), context=1, env_id="Hopper-v5")
    return Agent(algo, ActRecorder(), **(base | kw))


def test_rtg_loop_decreases_by_the_rewards():
    ag = agent("dt", target_return=100.0)
    res = evaluate(ag, episodes=1, seed=0, max_steps=6)
    conds = [c[2] for c in ag.model.calls]  # (1, K) each
    assert conds[0][0, -1].item() == pytest.approx(100.0)
    # at step 5 the window holds R_2..R_5; R_t+1 = R_t - r_t, so R_5 = 100 - (r_0+..+r_4)
    assert len(conds) == res.lengths[0] == 6
    assert conds[5][0, :-1].tolist() == pytest.approx(conds[4][0, 1:].tolist())  # the window slides
    first5 = 100.0 - conds[5][0, -1].item()
    assert 0 < first5 < res.returns[0]


@pytest.mark.parametrize("algo", ["cgm-noae", "dt"])
def test_rtg_loop_against_hand_computed_returns_to_go(algo):
    """Issue #19: the No-AE agent (and DT) is fed R_1 = target, R_t+1 = R_t - r_t, in its window."""
    import gymnasium as gym
    ag = agent(algo, target_return=3600.0)
    res = evaluate(ag, episodes=1, seed=3, max_steps=7)
    env = gym.make("Hopper-v5")  # replay the episode by hand: same reset seed, the recorder's action 0.1
    env.reset(seed=3)
    rewards = [env.step(np.full(3, 0.1, np.float32))[1] for _ in range(int(res.lengths[0]))]
    expected = [3600.0]
    for r in rewards[:-1]:
        expected.append(expected[-1] - r)
    seen = [c[2][0] for c in ag.model.calls]  # the window (K = 4) at each step
    assert [w[-1].item() for w in seen] == pytest.approx(expected, rel=1e-6)
    for t, w in enumerate(seen):  # left-padded: zeros, then R_max(1,t-2) .. R_t
        n = min(t + 1, 4)
        assert w[:4 - n].tolist() == [0.0] * (4 - n)
        assert w[4 - n:].tolist() == pytest.approx(expected[t + 1 - n:t + 1], rel=1e-6)
    assert res.returns[0] == pytest.approx(sum(rewards))


@pytest.mark.parametrize("algo, layer", [("cgm-noae", "decoder.embed"), ("dt", "embed_r")])
def test_returns_to_go_enter_both_networks_divided_by_1000(algo, layer):
    from cgm_lite.agents.registry import RTG_SCALE, build_model
    model = build_model(algo, preset("lesson", algo), 11, 3).eval()
    seen = []
    model.get_submodule(layer).register_forward_hook(lambda m, inp, out: seen.append(inp[0].clone()))
    B, K = 2, 5
    model(torch.zeros(B, K, 11), torch.zeros(B, K, 3), torch.full((B, K), 3600.0), torch.ones(B, K, dtype=torch.bool),
          torch.arange(K).repeat(B, 1))
    assert RTG_SCALE == 1000.0 and model.cfg.cond_scale == RTG_SCALE
    assert seen[0].flatten().tolist() == pytest.approx([3.6] * B * K)


def test_cgm_loop_asks_the_predictor_every_step_and_hides_a_t():
    pred = ConstPredictor()
    ag = agent("cgm", predictor=pred)
    evaluate(ag, episodes=2, seed=0, max_steps=5)
    assert len(pred.seen) == 5 and pred.seen[0].shape == (2, 11)  # raw states, both envs, every step
    s, a, c, m, ts = ag.model.calls[4]
    assert m[0].tolist() == [True] * 4 and ts[0].tolist() == [1, 2, 3, 4]
    assert torch.all(a[:, -1] == 0) and torch.allclose(a[:, :-1], torch.tensor(0.1))
    assert torch.allclose(c, torch.tensor(0.5))
    s0, _, _, m0, _ = ag.model.calls[0]
    assert m0[0].tolist() == [False, False, False, True] and torch.all(s0[:, :3] == 0)


def test_act_window_is_left_padded():
    ag = agent("cgm", predictor=ConstPredictor())
    states = np.arange(2 * 6 * 11, dtype=np.float32).reshape(2, 6, 11)
    act(ag, states, np.zeros((2, 6, 3), np.float32), np.zeros((2, 6), np.float32), t=1)
    s, _, _, m, ts = ag.model.calls[-1]
    assert m[0].tolist() == [False, False, True, True] and ts[0].tolist() == [0, 0, 0, 1]
    assert torch.equal(s[0, 2:], torch.from_numpy(states[0, :2]))


def test_act_normalises_the_raw_states():
    norm = ObsNormalizer(np.full(11, 1.0), np.full(11, 2.0), eps=0.0)
    ag = agent("cgm", predictor=ConstPredictor(), normalizer=norm)
    states = np.arange(2 * 3 * 11, dtype=np.float32).reshape(2, 3, 11)
    act(ag, states, np.zeros((2, 3, 3), np.float32), np.zeros((2, 3), np.float32), t=2)
    s = ag.model.calls[-1][0]
    np.testing.assert_allclose(s[:, 1:].numpy(), (states - 1.0) / 2.0)  # (obs - mean) / std, by hand
    assert torch.all(s[:, 0] == 0)  # the padded slot stays zero


def test_agent_bad_input():
    with pytest.raises(ValueError, match="needs its predictor"):
        agent("cgm")
    with pytest.raises(ValueError, match="needs a target_return"):
        agent("dt")
    with pytest.raises(ValueError, match="needs its predictor"):
        agent("act")
    with pytest.raises(ValueError, match="needs a target_return"):
        mlp_agent("rvs")
    with pytest.raises(ValueError, match=r"algo must be one of 'cgm', 'cgm-noae', 'dt', 'act', 'bc', 'rvs', "
                                         r"'iql', 'cql', got 'ppo'"):
        agent("ppo")
    with pytest.raises(ValueError, match="episodes must be a positive integer"):
        evaluate(mlp_agent("bc"), episodes=0)


@pytest.mark.parametrize("algo, conditioning", [("bc", "none"), ("rvs", "avg-rtg"), ("iql", "none"),
                                                ("cql", "none"), ("dt", "rtg"), ("act", "advantage")])
def test_agent_reads_conditioning_and_batches_from_the_registry(algo, conditioning):
    kw = {"target_return": 1.0, "predictor": ConstPredictor()}
    ag = (mlp_agent if algo in ("bc", "rvs", "iql", "cql") else agent)(algo, **kw)
    assert ag.conditioning == conditioning
    assert ag.batches == ("transitions" if algo in ("bc", "rvs", "iql", "cql") else "windows")


def test_rvs_loop_keeps_its_target_and_feeds_the_current_state():
    ag = mlp_agent("rvs", target_return=2.5)
    res = evaluate(ag, episodes=2, seed=0, max_steps=5)
    assert len(ag.model.calls) == 5 and res.lengths.tolist() == [5, 5]
    assert res.success is None and "success_rate" not in res.summary()  # Hopper has no goal to reach
    for s, c in ag.model.calls:
        assert s.shape == (2, 11) and c.shape == (2,)
        assert c.tolist() == [2.5, 2.5]  # omega stays; an RTG loop would subtract the rewards
    # the states are the envs' current ones, one step apart
    assert not torch.equal(ag.model.calls[0][0], ag.model.calls[1][0])


@pytest.mark.parametrize("algo", ["bc", "iql", "cql"])
def test_unconditioned_mlp_agents_get_zeros_and_the_normalised_state(algo):
    norm = ObsNormalizer(np.full(11, 1.0), np.full(11, 2.0), eps=0.0)
    ag = mlp_agent(algo, normalizer=norm)
    states = np.arange(2 * 3 * 11, dtype=np.float32).reshape(2, 3, 11)
    out = act(ag, states, np.zeros((2, 3, 3), np.float32), np.zeros((2, 3), np.float32), t=1)
    s, c = ag.model.calls[-1]
    np.testing.assert_allclose(s.numpy(), (states[:, 1] - 1.0) / 2.0)  # the state at t only, normalised
    assert torch.equal(c, torch.zeros(2)) and out.shape == (2, 3)
    res = evaluate(mlp_agent(algo), episodes=1, seed=0, max_steps=3)
    assert res.lengths.tolist() == [3]


@pytest.fixture(scope="module")
def small():
    return load_dataset("hopper-medium-replay", size=3000, progress=False)


@pytest.mark.parametrize("algo", ["bc", "dt", "cgm-noae", "cgm", "act", "rvs", "iql", "cql"])
def test_train_save_load_evaluate_batched_equals_sequential(tmp_path, small, algo):
    cfg = preset("lesson").override({"value": {"steps": 20}, "predictor": {"steps": 20},
                                     "train": {"steps": 6}})
    res = train_agent(small, algo, cfg, out_dir=tmp_path, progress=False)
    assert res.steps == 6
    ag = load_agent(tmp_path / "checkpoint.pt", env_id="Hopper-v5")
    assert ag.algo == algo and ag.info["dataset"] == "hopper-medium-replay"
    assert ag.info["preset"] == "lesson" and ag.info["steps"] == 6
    mlp = algo in ("bc", "rvs", "iql", "cql")
    assert ag.context == (1 if mlp else 20) and (ag.predictor is not None) == (algo in ("cgm", "act"))
    assert (ag.target_return is not None) == (algo in ("dt", "cgm-noae", "rvs"))
    # the agent carries the training data's statistics
    obs = small.observations.astype(np.float64)
    np.testing.assert_allclose(ag.normalizer.mean.numpy(), obs.mean(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(ag.normalizer.scale.numpy(), obs.std(0) + 1e-3, rtol=1e-5)
    a = evaluate(ag, episodes=3, seed=7, max_steps=60)
    b = evaluate(ag, episodes=3, seed=7, max_steps=60, batched=False)
    np.testing.assert_allclose(a.returns, b.returns, rtol=1e-4)
    np.testing.assert_array_equal(a.lengths, b.lengths)
    with pytest.raises(ValueError, match="trained for Hopper-v5, not Walker2d-v5"):
        load_agent(tmp_path / "checkpoint.pt", env_id="Walker2d-v5")


def test_load_agent_refuses_a_checkpoint_of_the_previous_format(tmp_path):
    path = tmp_path / "old.pt"
    for old in ("cgm_lite-checkpoint-1", "cgm_lite-checkpoint-2"):
        torch.save({"format": old, "step": 3, "model": {}, "model_config": {},
                    "extra": {"algo": "bc", "env_id": "Hopper-v5"}}, path)
        with pytest.raises(ValueError, match=rf"is not a cgm_lite checkpoint \(format '{old}', "
                                             r"expected 'cgm_lite-checkpoint-3'\)"):
            load_agent(path)
    torch.save({"format": "cgm_lite-checkpoint-3", "step": 0, "model_config": {}, "model": {},
                "extra": {}}, tmp_path / "plain.pt")  # a training checkpoint without an agent
    with pytest.raises(ValueError, match="without an agent"):
        load_agent(tmp_path / "plain.pt")


def test_cli_train_then_evaluate(tmp_path):
    import json
    import subprocess
    import sys
    run = lambda *a: subprocess.run([sys.executable, "-m", "cgm_lite", *a], capture_output=True,  # noqa
                                    text=True, timeout=300)
    p = run("train", "--dataset", "hopper-medium-replay", "--size", "2000", "--algo", "bc", "--steps", "5",
            "--eval-every", "5", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    # the first line: what the run trains in
    assert p.stdout.splitlines()[0] == "[train] bc on hopper-medium-replay; precision: fp32 (the MLP agents train in fp32 in every recipe)"
    assert "update       5: normalised" in p.stdout  # the learning curve, printed
    assert [c["step"] for c in torch.load(tmp_path / "checkpoint.pt", weights_only=True)["curve"]] == [5]
    p = run("evaluate", "--checkpoint", str(tmp_path / "checkpoint.pt"), "--episodes", "2",
            "--json", str(tmp_path / "e.json"))
    assert p.returncode == 0, p.stderr
    out = json.loads((tmp_path / "e.json").read_text())
    assert out["episodes"] == 2 and out["algo"] == "bc" and "normalized_mean" in out
    p = run("evaluate", "--checkpoint", str(tmp_path / "missing.pt"))
    assert p.returncode == 2 and "no checkpoint at" in p.stderr


def test_pipeline_command_writes_summary_report_and_curve_then_resumes(tmp_path, small, capsys):
    """Issue #18: the headless main job's stages, its summary.json / report.md / curve.png, and a rerun."""
    import json

    import cgm_lite.cli
    argv = ["pipeline", "--dataset", "hopper-medium-replay", "--size", "3000", "--algo", "bc", "--steps", "20",
            "--eval-every", "10", "--episodes", "2", "--out", str(tmp_path)]
    assert cgm_lite.cli.main(argv) == 0
    cap = capsys.readouterr()
    # one display over the stages (stderr is not a terminal here: lines, not a redrawn bar)
    shown = [ln.split("]")[0] + "]" for ln in cap.err.splitlines() if ln.startswith("[")]
    assert sorted(set(shown), key=shown.index) == ["[1/4 dataset]", "[2/4 training]", "[3/4 evaluation]",
                                                   "[4/4 report]"]
    assert all(re.search(r"\| all stages \d+%, \d+\.\d min left$", ln) for ln in cap.err.splitlines()
               if ln.startswith("["))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert f"[pipeline] bc on hopper-medium-replay: normalised {summary['score']['normalized_mean']:.1f}" in cap.out
    ev = json.loads((tmp_path / "evaluation.json").read_text())
    assert summary["updates"] == 20 and [p["step"] for p in summary["curve"]] == [10, 20]
    assert summary["score"]["normalized_mean"] == ev["normalized_mean"] and summary["score"]["episodes"] == 2
    assert [s["stage"] for s in summary["stages"]] == ["dataset", "training", "evaluation"]
    report = (tmp_path / "report.md").read_text()
    assert f"{ev['normalized_mean']:.1f} +- {ev['normalized_std']:.1f}" in report and "| 20 |" in report
    assert (tmp_path / "curve.png").stat().st_size > 1000
    before = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert cgm_lite.cli.main(argv) == 0  # a rerun: training is finished, nothing is retrained
    after = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert after["step"] == 20 and after["losses"] == before["losses"] and after["curve"] == before["curve"]
    assert state_dicts_equal_raw(after["model"], before["model"])
    assert "trained bc for 20 updates" in capsys.readouterr().out


def state_dicts_equal_raw(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
