"""train_agent and load_agent for every algorithm of the registry: the sampler, the reward scale and the
conditioning each one trains on, the checkpoint's agent (same actions as the trained model), exact
resume of the weights and of the learning curve."""
import numpy as np
import pytest
import torch

import cgm_lite.experiments.pipeline as pipeline
from cgm_lite.advantage.gae import returns_to_go
from cgm_lite.advantage.value import act_reward_scale
from cgm_lite.agents.registry import ALGOS, algo_spec, build_model
from cgm_lite.agents.rvs import average_rewards_to_go, target_omega
from cgm_lite.config import preset
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.data.transitions import TransitionSampler
from cgm_lite.experiments.pipeline import EVAL_SEED, TARGET_RETURN, load_agent, train_agent
from cgm_lite.experiments.rollout import Agent, act
from cgm_lite.experiments.train import TrainResult, load_checkpoint
from cgm_lite.mdi.windows import WindowSampler
from tests.toys import state_dicts_equal, toy_dataset

pytestmark = pytest.mark.usefixtures("one_thread")

OBS, ACT, K = 5, 2, 4
MLPS = ("bc", "rvs", "iql", "cql")


def tiny(algo, **train):
    return preset("lesson", algo).override({
        "value": {"steps": 5, "hidden": 16, "batch_size": 32},
        "predictor": {"steps": 5, "hidden": 16, "batch_size": 32},
        "model": {"embed_dim": 16, "context": K},
        "mlp": {"hidden": 16},
        "iql": {"expectile": 0.8}, "cql": {"n_actions": 3},  # not the defaults: load_agent must read them
        "train": {"steps": 3, "batch_size": 16, "warmup_steps": 0, "lr": 3e-3} | train})


@pytest.fixture(scope="module")
def ds():
    return toy_dataset(300, OBS, ACT, episode=30, env_id="Hopper-v5")  # Hopper's label, toy sizes


@pytest.fixture()
def captured(monkeypatch):
    """What train_agent hands to the training loop (the model, the sampler, the config) and the predictor."""
    seen = {}
    real_train, real_stage = pipeline.train, pipeline.advantage_stage

    def train(model, sampler, cfg, **kw):
        seen.update(model=model, sampler=sampler, train_cfg=cfg, kw=kw)
        return real_train(model, sampler, cfg, **kw)

    def stage(*a, **kw):
        ae, pred = real_stage(*a, **kw)
        seen.update(ae=ae, predictor=pred)
        return ae, pred

    monkeypatch.setattr(pipeline, "train", train)
    monkeypatch.setattr(pipeline, "advantage_stage", stage)
    return seen


def histories(E=3, T=7, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.normal(size=(E, T, OBS)).astype(np.float32) * 2 + 1,
            np.tanh(rng.normal(size=(E, T, ACT))).astype(np.float32),
            rng.normal(size=(E, T)).astype(np.float32))


@pytest.mark.parametrize("algo", list(ALGOS))
def test_load_agent_acts_like_the_trained_model(tmp_path, ds, captured, algo):
    cfg = tiny(algo)
    res = train_agent(ds, algo, cfg, seed=1, out_dir=tmp_path, progress=False)
    assert res.steps == 3 and res.checkpoint == tmp_path / "checkpoint.pt"
    trained = captured["model"]
    loaded = load_agent(tmp_path / "checkpoint.pt")
    assert loaded.algo == algo and type(loaded.model) is type(trained) and loaded.model.cfg == trained.cfg
    assert state_dicts_equal(loaded.model, trained)
    if algo == "iql":
        assert loaded.model.iql.expectile == 0.8
    if algo == "cql":
        assert loaded.model.cql.n_actions == 3
    spec = algo_spec(algo)
    context = K if spec.batches == "windows" else 1
    assert loaded.context == context and loaded.env_id == "Hopper-v5" and loaded.info["steps"] == 3
    norm = ObsNormalizer.from_dataset(ds)
    np.testing.assert_allclose(loaded.normalizer.mean.numpy(), norm.mean.numpy(), rtol=1e-6)
    predictor = captured.get("predictor")
    if spec.conditioning == "advantage":
        obs = ds.observations[:20]
        np.testing.assert_allclose(loaded.predictor.predict(obs), predictor.predict(obs), rtol=1e-6, atol=1e-7)
    else:
        assert loaded.predictor is None and "predictor" not in captured
    # the same actions as the model in memory, on hand-made histories at several steps
    me = Agent(algo, trained.eval(), norm, context, "Hopper-v5", predictor=predictor,
               target_return=loaded.target_return)
    torch.manual_seed(1)  # the model as train_agent built it, before any update
    fresh = build_model(algo, cfg, OBS, ACT).eval()
    if algo == "rvs":
        fresh.cond_scale.copy_(trained.cond_scale)
    first = Agent(algo, fresh, norm, context, "Hopper-v5", predictor=predictor, target_return=loaded.target_return)
    states, actions, conds = histories()
    moved = 0.0
    for t in (0, 2, 6):
        a_loaded, a_trained = act(loaded, states, actions, conds, t), act(me, states, actions, conds, t)
        assert a_loaded.shape == (3, ACT)
        np.testing.assert_allclose(a_loaded, a_trained, rtol=1e-6, atol=1e-7)
        moved = max(moved, float(np.abs(a_trained - act(first, states, actions, conds, t)).max()))
    assert moved > 1e-5  # the three updates changed the actions: the check could tell a fresh model apart


@pytest.mark.parametrize("algo, sampler_cls", [("cgm", WindowSampler), ("dt", WindowSampler),
                                               ("bc", TransitionSampler), ("iql", TransitionSampler)])
def test_the_sampler_follows_the_registry(tmp_path, ds, captured, algo, sampler_cls):
    train_agent(ds, algo, tiny(algo, steps=1), out_dir=tmp_path, progress=False)
    s = captured["sampler"]
    assert type(s) is sampler_cls
    if sampler_cls is WindowSampler:
        assert s.context == K
        want = captured["ae"].advantages if algo == "cgm" else returns_to_go(ds.rewards, ds.terminals,
                                                                            ds.timeouts)
        np.testing.assert_allclose(s.cond, want, rtol=1e-6)


@pytest.mark.parametrize("algo, scale", [("bc", 1.0), ("rvs", 1.0), ("iql", "act"), ("cql", 1.0)])
def test_rewards_and_conditioning_of_the_mlp_agents(tmp_path, ds, captured, algo, scale):
    train_agent(ds, algo, tiny(algo, steps=1), out_dir=tmp_path, progress=False)
    b = captured["sampler"].batch(np.arange(len(ds)))
    factor = act_reward_scale(ds) if scale == "act" else scale
    assert factor != 1.0 or scale == 1.0
    np.testing.assert_allclose(b.rewards.numpy(), ds.rewards * factor, rtol=1e-5)
    state = load_checkpoint(tmp_path / "checkpoint.pt")
    if algo == "rvs":
        omega = average_rewards_to_go(ds)
        np.testing.assert_allclose(b.cond.numpy(), omega, rtol=1e-6)
        # omega enters the MLP divided by its spread; the test-time target is the quantile of the starts
        assert captured["model"].cond_scale.item() == pytest.approx(float(np.std(omega)), rel=1e-6)
        assert state["extra"]["target_return"] == pytest.approx(target_omega(ds))
    else:
        assert torch.equal(b.cond, torch.zeros(len(ds))) and "target_return" not in state["extra"]
    assert (state["extra"]["obs_dim"], state["extra"]["act_dim"]) == (OBS, ACT)


def test_cql_reward_scale_act_is_honoured(tmp_path, ds, captured):
    cfg = tiny("cql", steps=1).override({"cql": {"reward_scale": "act"}})
    train_agent(ds, "cql", cfg, out_dir=tmp_path, progress=False)
    np.testing.assert_allclose(captured["sampler"].batch([0, 1]).rewards.numpy(),
                               ds.rewards[:2] * act_reward_scale(ds), rtol=1e-5)


def test_rtg_agents_carry_the_envs_target(tmp_path, ds):
    train_agent(ds, "dt", tiny("dt", steps=1), out_dir=tmp_path, progress=False)
    assert load_agent(tmp_path / "checkpoint.pt").target_return == TARGET_RETURN["Hopper-v5"] == 3600.0
    with pytest.raises(ValueError, match="has no target return"):
        train_agent(toy_dataset(60, env_id="Ant-v5"), "dt", tiny("dt"), out_dir=tmp_path / "x", progress=False)


def test_the_default_config_is_the_lesson_preset_with_the_recipe(monkeypatch, ds):
    seen = {}
    monkeypatch.setattr(pipeline, "train", lambda model, sampler, cfg, **kw: seen.update(cfg=cfg, kw=kw) or
                        TrainResult(0, [], 0.0, None))
    for algo in ("bc", "cql", "dt"):
        train_agent(ds, algo, out_dir="unused", progress=False)
        assert seen["cfg"] == preset("lesson", algo).train
        assert seen["kw"]["evaluate"] is None and seen["kw"]["eval_every"] == 0
    assert preset("lesson", "bc").train.batch_size == 256  # so the check above tells recipe from preset


def test_the_learning_curve_plays_eval_episodes_from_eval_seed(monkeypatch, tmp_path, ds):
    calls = []

    class Fake:
        def summary(self):
            return {"normalized_mean": 1.23456, "normalized_std": 0.5, "return_mean": 10.0, "length_mean": 20.0}

    def fake_evaluate(agent, episodes, seed):
        calls.append((agent.algo, agent.target_return, agent.context, episodes, seed, agent.model.training))
        return Fake()

    monkeypatch.setattr(pipeline, "evaluate", fake_evaluate)
    res = train_agent(ds, "rvs", tiny("rvs", steps=4), out_dir=tmp_path, progress=False, eval_every=2,
                      eval_episodes=3)
    assert EVAL_SEED == 100
    assert calls == [("rvs", pytest.approx(target_omega(ds)), 1, 3, 100, False)] * 2
    assert [p["step"] for p in res.curve] == [2, 4] and res.curve[0]["normalized_mean"] == 1.235  # rounded


def test_train_agent_resumes_weights_and_curve_exactly(tmp_path):
    """BC on 3000 Hopper transitions with a real MuJoCo learning curve (2 episodes every 3 updates):
    interrupted after 4 updates and resumed, it ends where the uninterrupted run ends."""
    from cgm_lite.data import load_dataset
    small = load_dataset("hopper-medium-replay", size=3000, progress=False)
    cfg = preset("lesson", "bc").override({"train": {"steps": 6, "batch_size": 32}, "mlp": {"hidden": 32}})
    kw = dict(progress=False, eval_every=3, eval_episodes=2)
    full = train_agent(small, "bc", cfg, out_dir=tmp_path / "a", **kw)
    part = train_agent(small, "bc", cfg, out_dir=tmp_path / "b", stop_after=4, **kw)
    assert part.steps == 4 and [p["step"] for p in part.curve] == [3]
    rest = train_agent(small, "bc", cfg, out_dir=tmp_path / "b", **kw)
    assert rest.steps == 6 and rest.losses == full.losses
    a, b = load_checkpoint(tmp_path / "a" / "checkpoint.pt"), load_checkpoint(tmp_path / "b" / "checkpoint.pt")
    assert a["model"].keys() == b["model"].keys() and all(torch.equal(a["model"][k], b["model"][k])
                                                          for k in a["model"])
    keys = ("step", "normalized_mean", "normalized_std", "return_mean", "length_mean")
    scores = lambda r: [tuple(p[k] for k in keys) for p in r.curve]  # noqa: E731
    assert scores(rest) == scores(full) and [p["step"] for p in full.curve] == [3, 6]
    assert full.curve[0]["return_mean"] != full.curve[1]["return_mean"]  # the two points tell steps apart
    assert b["curve"] == rest.curve


def test_dataset_fingerprint_is_the_recipe_or_a_hash_of_the_arrays():
    from cgm_lite.experiments.pipeline import dataset_fingerprint
    from tests.toys import toy_dataset
    ds = toy_dataset(50)
    ds.meta = {}
    a = dataset_fingerprint(ds)
    assert len(a) == 12 and a == dataset_fingerprint(toy_dataset(50))  # same arrays, same hash
    other = toy_dataset(50)
    other.rewards[0] += 1.0
    other.meta = {}
    assert dataset_fingerprint(other) != a
    ds.meta["fingerprint"] = "recipe-abc"
    assert dataset_fingerprint(ds) == "recipe-abc"  # a regenerated dataset's recipe wins


def test_dataset_arrays_hash_tells_apart_arrays_one_recipe_gave_on_two_machines(tmp_path):
    """Same recipe fingerprint, other arrays (as on another kind of processor): the hash differs, and a
    checkpoint made on the one is not resumed on the other."""
    import hashlib

    import pytest as _pytest
    from cgm_lite.config import preset
    from cgm_lite.experiments.pipeline import dataset_arrays_hash, made_on_other_data, train_agent
    from tests.toys import toy_dataset
    here, there = toy_dataset(200), toy_dataset(200)
    there.rewards[7] = np.nextafter(there.rewards[7], np.float32(np.inf))  # one last bit
    here.meta = dict(here.meta, fingerprint="recipe-abc")
    there.meta = dict(there.meta, fingerprint="recipe-abc")
    by_hand = hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes()
                                      for a in (here.observations, here.actions, here.rewards))).hexdigest()[:12]
    assert dataset_arrays_hash(here) == by_hand != dataset_arrays_hash(there)
    cfg = preset("lesson", "bc").override({"train": {"steps": 4, "checkpoint_every": 2}})
    train_agent(here, "bc", cfg, out_dir=tmp_path, progress=False)
    assert made_on_other_data(tmp_path, here) is None and made_on_other_data(tmp_path / "none", there) is None
    assert f"trained on arrays {by_hand}, these are {dataset_arrays_hash(there)}" in made_on_other_data(tmp_path, there)
    with _pytest.raises(ValueError, match="holds a run on other data than"):
        train_agent(there, "bc", cfg.override({"train": {"steps": 8}}), out_dir=tmp_path, progress=False)
    # a checkpoint from before the hash was recorded: checked on its observation statistics
    ckpt = tmp_path / "checkpoint.pt"
    state = torch.load(ckpt, weights_only=True)
    state["extra"].pop("dataset_arrays")
    torch.save(state, ckpt)
    assert made_on_other_data(tmp_path, there) is None  # other rewards, the same observations: not seen
    moved = toy_dataset(200)
    moved.meta = dict(moved.meta, fingerprint="recipe-abc")
    moved.observations[7, 0] += 1e-3  # (a last-bit change in one of 200 states moves the mean below float32's grain)
    assert "other observation statistics" in made_on_other_data(tmp_path, moved)
    assert train_agent(here, "bc", cfg.override({"train": {"steps": 6}}), out_dir=tmp_path, progress=False).steps == 6


def test_resume_refuses_another_dataset(tmp_path):
    import pytest as _pytest
    from cgm_lite.config import preset
    from cgm_lite.experiments.pipeline import train_agent
    from tests.toys import toy_dataset
    cfg = preset("lesson", "bc").override({"train": {"steps": 4, "checkpoint_every": 2}})
    train_agent(toy_dataset(200), "bc", cfg, out_dir=tmp_path, progress=False)
    other = toy_dataset(200, seed=1)
    with _pytest.raises(ValueError, match="other data than toy gives here .its checkpoint was trained on another "
                                          "dataset .fingerprint"):
        train_agent(other, "bc", cfg.override({"train": {"steps": 8}}), out_dir=tmp_path, progress=False)


def test_a_finished_advantage_stage_is_kept_and_reused(tmp_path, ds, monkeypatch):
    """A rerun skips V, relabelling and c(s) (their file in the run folder), with the same labels; a stage
    file made with other settings is refused."""
    calls, real = [], pipeline.advantage_stage

    def counting(*a, **kw):
        calls.append(1)
        return real(*a, **kw)

    monkeypatch.setattr(pipeline, "advantage_stage", counting)
    cfg = tiny("cgm")
    pipeline.train_agent(ds, "cgm", cfg, out_dir=tmp_path, progress=False)
    assert len(calls) == 1 and (tmp_path / pipeline.ADVANTAGE_FILE).exists()
    first = torch.load(tmp_path / pipeline.ADVANTAGE_FILE, weights_only=True)
    fresh = real(ds, cfg, 0, ObsNormalizer.from_dataset(ds), False)[0]  # recomputed by hand: the same labels
    assert np.array_equal(first["advantages"].numpy(), np.asarray(fresh.advantages, np.float32))
    longer = cfg.override({"train": {"steps": 5}})
    res = pipeline.train_agent(ds, "cgm", longer, out_dir=tmp_path, progress=False)
    assert len(calls) == 1 and res.steps == 5  # resumed without redoing the stage
    with pytest.raises(ValueError, match=r"advantage_stage.pt was made with other settings \(gae differ"):
        pipeline.train_agent(ds, "cgm", longer.override({"gae": {"lam": 0.5}}), out_dir=tmp_path, progress=False)
    # a stage file from before the arrays were recorded is still reused; one made on other arrays is not
    old = dict(first, key={k: v for k, v in first["key"].items() if k != "dataset_arrays"})
    torch.save(old, tmp_path / pipeline.ADVANTAGE_FILE)
    (tmp_path / "checkpoint.pt").unlink()
    pipeline.train_agent(ds, "cgm", cfg, out_dir=tmp_path, progress=False)
    assert len(calls) == 1
    torch.save(dict(first, key=first["key"] | {"dataset_arrays": "0123456789ab"}), tmp_path / pipeline.ADVANTAGE_FILE)
    (tmp_path / "checkpoint.pt").unlink()
    with pytest.raises(ValueError, match=r"its advantage stage was made on arrays 0123456789ab"):
        pipeline.train_agent(ds, "cgm", cfg, out_dir=tmp_path, progress=False)
