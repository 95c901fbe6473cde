"""The experiment grid (cgm_lite/experiments/grid.py): spec checks, trial list, results store, tables,
and the tiny grid on a local Ray with 2 CPUs: complete, then interrupted and resumed."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cgm_lite.data import load_dataset
from cgm_lite.experiments import grid as G
from cgm_lite.experiments.pipeline import dataset_arrays_hash

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "experiments" / "tiny.toml"


def spec(**kw):
    d = {"datasets": ["hopper-medium-replay"], "algos": ["cgm"], "seeds": [0], "updates": 100} | kw
    return G.spec_from_dict(d, "t")


# ---- the spec ----

@pytest.mark.parametrize("change, message", [
    ({"datasets": ["hopper-medium-replya"]}, r"unknown dataset 'hopper-medium-replya'\. Did you mean 'hopper-medium-replay'"),
    ({"algos": ["ppo"]}, r"spec key 'algos': unknown value 'ppo'; valid values: cgm, cgm-noae, dt, act"),
    ({"variants": ["full", "z"]}, r"spec key 'variants': unknown value 'z'; valid values: full, a, b, c, d, e, f"),
    ({"seeds": [0, 0]}, r"'seeds' must be a non-empty list of distinct integers"),
    ({"algos": "cgm"}, r"spec key 'algos' must be a non-empty list, got 'cgm'"),
    ({"updates": 0}, r"updates must be"),
    ({"preset": "huge"}, r"preset must be one of"),
    ({"overrides": {"train": {"lr": -1.0}}}, r"lr"),
    ({"epochs": 3}, r"unknown spec key 'epochs'; valid keys: datasets, algos, seeds, variants"),
])
def test_a_bad_spec_names_the_key_and_the_valid_values(change, message):
    with pytest.raises(ValueError, match=message):
        spec(**change)


def test_variants_need_a_cgm_algorithm():
    with pytest.raises(ValueError, match=r"ablations of CGM, but no CGM algorithm \(cgm, cgm-noae\)"):
        spec(algos=["dt"], variants=["a"])


def test_load_spec_reads_toml_and_reports_bad_files(tmp_path):
    s = G.load_spec(TINY)
    assert s.name == "tiny" and s.datasets == ("hopper-medium-replay", "hopper-random") and s.seeds == (0, 1)
    bad = tmp_path / "bad.toml"
    bad.write_text("datasets = [")
    with pytest.raises(ValueError, match="bad.toml is not valid TOML"):
        G.load_spec(bad)
    with pytest.raises(FileNotFoundError, match="no grid spec at"):
        G.load_spec(tmp_path / "missing.toml")


def test_trials_cross_datasets_algos_variants_seeds():
    s = spec(datasets=["hopper-medium-replay", "walker2d-medium"], algos=["cgm", "dt"], variants=["full", "a"],
             seeds=[0, 1])
    ids = [t.id for t in G.trials(s)]
    # per seed and dataset: cgm full, cgm-a, dt (no variants); seed 0 everywhere before seed 1
    assert len(ids) == 2 * 2 * 3 and len(set(ids)) == len(ids)
    assert ids[:6] == ["hopper-medium-replay__cgm__seed0", "hopper-medium-replay__cgm-a__seed0",
                       "hopper-medium-replay__dt__seed0", "walker2d-medium__cgm__seed0",
                       "walker2d-medium__cgm-a__seed0", "walker2d-medium__dt__seed0"]
    assert all(i.endswith("seed1") for i in ids[6:])
    # the table columns, once each: a CGM algo once per variant, the others once
    assert G.columns(s) == ["cgm", "cgm-a", "dt"]
    assert G.columns(spec(algos=["dt", "cgm-noae", "cgm"], variants=["b", "full"])) == ["dt", "cgm-noae-b", "cgm-noae",
                                                                                     "cgm-b", "cgm"]


def test_only_selects_a_part_of_the_grid_in_grid_order():
    s = spec(datasets=["hopper-medium-replay", "walker2d-medium"], algos=["cgm", "dt"], variants=["full", "a"],
             seeds=[0, 1])
    only = G.parse_only(["dataset=walker2d-medium", "algo=cgm", "seed=1,0"])
    assert only == {"dataset": ["walker2d-medium"], "algo": ["cgm"], "seed": ["1", "0"]}
    # written out by hand: walker2d-medium's cgm trials (both variants), seed 0 before seed 1
    assert [t.id for t in G.select(s, only)] == [
        "walker2d-medium__cgm__seed0", "walker2d-medium__cgm-a__seed0",
        "walker2d-medium__cgm__seed1", "walker2d-medium__cgm-a__seed1"]
    assert [t.id for t in G.select(s, {"variant": ["a"]})] == [
        "hopper-medium-replay__cgm-a__seed0", "walker2d-medium__cgm-a__seed0",
        "hopper-medium-replay__cgm-a__seed1", "walker2d-medium__cgm-a__seed1"]
    assert len(G.select(s, None)) == 12
    assert [t.id for t in G.select(s, {"algo": ["dt"], "variant": ["full"], "seed": ["0"]})] == [
        "hopper-medium-replay__dt__seed0", "walker2d-medium__dt__seed0"]


@pytest.mark.parametrize("items, message", [
    (["dataset"], r"--only takes KEY=VALUE\[,VALUE...\] \(keys: dataset, algo, variant, seed\), got 'dataset'"),
    (["algo="], r"--only takes KEY=VALUE"),
    (["env=hopper"], r"--only: unknown key 'env'; valid keys: dataset, algo, variant, seed"),
    (["algo=iql"], r"--only algo: 'iql' is not in the spec; the spec's values: cgm, dt"),
    (["seed=one"], r"--only seed: seeds are integers, got \['one'\]"),
    (["seed=5"], r"--only seed: 5 is not in the spec; the spec's values: 0, 1"),
    (["algo=dt", "variant=a"], r"no trial of 't' has all of these \(variants other than 'full' apply to cgm, cgm-noae"),
])
def test_a_bad_only_names_what_is_wrong_and_what_is_allowed(items, message):
    s = spec(algos=["cgm", "dt"], seeds=[0, 1], variants=["full", "a"])
    with pytest.raises(ValueError, match=message):
        G.select(s, G.parse_only(items))


def test_trial_config_is_the_recipe_with_the_spec_on_top():
    s = spec(algos=["cgm", "bc"], variants=["full", "c"], overrides={"train": {"lr": 5e-4}}, updates=1234)
    by_id = {t.id: G.trial_config(s, t) for t in G.trials(s)}
    c = by_id["hopper-medium-replay__cgm-c__seed0"]
    assert (c.model.ablation, c.train.steps, c.train.lr, c.train.bf16) == ("c", 1234, 5e-4, "auto")
    b = by_id["hopper-medium-replay__bc__seed0"]
    assert (b.model.ablation, b.train.steps, b.train.batch_size, b.train.bf16) == (None, 1234, 256, False)


@pytest.mark.parametrize("path", sorted((ROOT / "experiments").glob("*.toml")), ids=lambda p: p.name)
def test_every_committed_spec_loads_and_builds_its_trials(path):
    spec = G.load_spec(path)
    todo = G.trials(spec)
    assert spec.name == path.stem and todo
    for t in todo:  # every trial's config passes the dataclasses' checks
        cfg = G.trial_config(spec, t)
        assert cfg.train.steps == spec.updates


AMX = "Intel(R) Xeon(R) Platinum 8480+, bf16 units: amx_bf16 avx512_bf16"
NO_UNITS = "Intel(R) Xeon(R) Processor @ 2.00GHz, no bf16 units"


def test_bf16_trials_on_a_cpu_without_bf16_units_are_warned_about():
    s = spec(algos=["cgm", "bc"], overrides={"train": {"bf16": True}})   # bf16 forced; bc's loss stays fp32
    todo = G.trials(s)
    msg = G.bf16_warning(s, todo, NO_UNITS)
    assert "2 of the 2 trials to run train with bf16" in msg and "bf16 = false" in msg and NO_UNITS in msg
    assert G.bf16_warning(s, todo, AMX) is None
    fp32 = spec(algos=["cgm"], overrides={"train": {"bf16": False}})
    assert G.bf16_warning(fp32, G.trials(fp32), NO_UNITS) is None
    auto = spec(algos=["cgm", "bc"])                  # the recipe's "auto": fp32 on such a CPU, no warning
    assert G.bf16_warning(auto, G.trials(auto), NO_UNITS) is None


# ---- the results store ----

def test_a_changed_spec_is_refused_naming_the_difference(tmp_path):
    s = spec()
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "spec.json").write_text(json.dumps(s.to_dict()))
    G.check_spec_unchanged(s, tmp_path / "t")  # the same spec: fine
    G.check_spec_unchanged(spec(seeds=[0, 1], algos=["cgm", "dt"]), tmp_path / "t")  # a grown grid: fine
    with pytest.raises(ValueError, match=r"the spec changed under .*\(updates: 100 there, 200 now\)"):
        G.check_spec_unchanged(spec(updates=200), tmp_path / "t")
    with pytest.raises(ValueError, match=r"\(datasets: \['hopper-medium-replay'\] there, \['walker2d-medium'\] now\)"):
        G.check_spec_unchanged(spec(datasets=["walker2d-medium"]), tmp_path / "t")  # a removed entry


def test_a_truncated_result_is_reported_and_ignored(tmp_path, capsys):
    p = tmp_path / "x.json"
    p.write_text('{"format": "cgm_lite-trial-1", "score": {"normal')
    assert G.read_result(p) is None
    assert "x.json is not a readable result" in capsys.readouterr().out
    assert G.read_result(tmp_path / "missing.json") is None


def test_an_unreachable_address_fails_within_seconds():
    t0 = time.time()
    with pytest.raises(ValueError, match=r"cannot reach a Ray cluster at 127.0.0.1:9"):
        G.check_address("127.0.0.1:9")          # nothing listens on the discard port
    with pytest.raises(ValueError, match=r"cannot reach a Ray cluster at ray://no-such-head.invalid:10001"):
        G.check_address("ray://no-such-head.invalid:10001", timeout=1.0)  # the name does not resolve
    with pytest.raises(ValueError, match=r"--address must be HOST:PORT"):
        G.check_address("nowhere")
    assert time.time() - t0 < 10


def test_aggregate_gives_mean_and_std_over_seeds(tmp_path):
    s = spec(algos=["cgm", "dt"], seeds=[0, 1, 2])
    scores = {"cgm": [10.0, 20.0, 30.0], "dt": [5.0, 7.0]}  # dt seed 2 missing
    (tmp_path / "t").mkdir()
    for algo, xs in scores.items():
        for seed, x in enumerate(xs):
            (tmp_path / "t" / f"hopper-medium-replay__{algo}__seed{seed}.json").write_text(
                json.dumps({"format": G.RESULT_FORMAT, "score": {"normalized_mean": x}}))
    text, rows = G.aggregate(s, tmp_path)
    by = {r["algo"]: r for r in rows}
    assert (by["cgm"]["mean"], by["cgm"]["std"], by["cgm"]["n"]) == (20.0, 8.16, 3)  # population std
    assert (by["dt"]["mean"], by["dt"]["std"], by["dt"]["n"], by["dt"]["of"]) == (6.0, 1.0, 2, 3)
    assert "| hopper-medium-replay | 20.0 ± 8.2 (3/3) | 6.0 ± 1.0 (2/3) |" in text
    assert (tmp_path / "t" / "table.csv").read_text().splitlines()[1] == "hopper-medium-replay,cgm,3,3,20.0,8.16"


def test_aggregate_leaves_the_std_of_a_single_seed_empty(tmp_path):
    s = spec(algos=["cgm"], seeds=[0, 1])
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "hopper-medium-replay__cgm__seed0.json").write_text(
        json.dumps({"format": G.RESULT_FORMAT, "score": {"normalized_mean": 12.5}}))
    text, rows = G.aggregate(s, tmp_path)
    assert rows[0]["std"] is None and "| 12.5 (1/2) |" in text
    assert (tmp_path / "t" / "table.csv").read_text().splitlines()[1] == "hopper-medium-replay,cgm,1,2,12.5,"


def test_mean_pm_std_shows_the_spread_only_over_several_seeds():
    assert G.mean_pm_std([10.0, 20.0, 30.0]) == "20.0 ± 8.2"      # population std sqrt(200/3)
    assert G.mean_pm_std([0.5, 1.0], "{:.2f}") == "0.75 ± 0.25"
    assert G.mean_pm_std([46.71]) == "46.7"                         # one seed: no "± 0.0"
    assert G.mean_std([46.71]) == (46.71, None) and G.mean_std([]) == (None, None)
    with pytest.raises(ValueError, match="at least one value"):
        G.mean_pm_std([])


# ---- parking cut-off trials (to continue them on another machine) ----

def fake_checkpoint(folder, step, extra=b"V"):
    import torch
    folder.mkdir(parents=True, exist_ok=True)
    torch.save({"step": step}, folder / "checkpoint.pt")
    (folder / "advantage_stage.pt").write_bytes(extra)


def test_park_copies_cut_off_trials_and_drops_finished_ones(tmp_path):
    s = spec(seeds=[0, 1, 2])
    results, cache, parked = tmp_path / "results", tmp_path / "cache", tmp_path / "parked"
    (results / "t").mkdir(parents=True)
    ids = [t.id for t in G.trials(s)]
    (results / "t" / f"{ids[0]}.json").write_text(json.dumps({"format": G.RESULT_FORMAT}))  # seed 0 done
    fake_checkpoint(cache / "t" / ids[0], 100)
    fake_checkpoint(parked / "t" / ids[0], 60)            # a stale parked copy of the finished trial
    fake_checkpoint(cache / "t" / ids[1], 30, b"V1")       # cut off at step 30
    fake_checkpoint(parked / "t" / ids[2], 70)            # parked elsewhere, further on than this cache
    fake_checkpoint(cache / "t" / ids[2], 20)
    out = G.park(s, results, cache, parked)
    assert out["parked"] == {ids[1]: 30, ids[2]: 70} and out["removed"] == [ids[0]]
    assert not (parked / "t" / ids[0]).exists()
    assert (parked / "t" / ids[1] / "advantage_stage.pt").read_bytes() == b"V1"
    assert out["bytes"] == sum(f.stat().st_size for d in (ids[1], ids[2]) for f in (parked / "t" / d).iterdir())


def test_unpark_takes_the_parked_checkpoint_only_when_it_is_further_on(tmp_path):
    s = spec(seeds=[0, 1, 2])
    cache, parked = tmp_path / "cache", tmp_path / "parked"
    ids = [t.id for t in G.trials(s)]
    for i, step in enumerate((40, 40, 40)):
        fake_checkpoint(parked / "t" / ids[i], step, b"P")
    fake_checkpoint(cache / "t" / ids[1], 90, b"C")        # the cache is further on: kept
    fake_checkpoint(cache / "t" / ids[2], 10, b"C")        # the cache is behind: replaced
    taken = G.unpark(s, G.trials(s), cache, parked)        # ids[0]: no cache at all (a fresh clone)
    assert taken == {ids[0]: 40, ids[2]: 40}
    assert [(cache / "t" / i / "advantage_stage.pt").read_bytes() for i in ids] == [b"P", b"C", b"P"]


def test_run_order_puts_trials_that_continue_first_furthest_on_first(tmp_path):
    s = spec(seeds=[0, 1, 2, 3, 4])
    ids = [t.id for t in G.trials(s)]
    fake_checkpoint(tmp_path / "t" / ids[3], 30)
    fake_checkpoint(tmp_path / "t" / ids[1], 70)
    fake_checkpoint(tmp_path / "t" / ids[4], 0)           # saved before its first update: nothing to finish
    order = [t.id for t, _ in G.run_order(s, G.trials(s), tmp_path)]
    assert order == [ids[1], ids[3], ids[0], ids[2], ids[4]]
    assert [t.id for t, _ in G.run_order(s, G.trials(s), tmp_path / "empty")] == ids   # no cache: grid order


def test_park_and_unpark_skip_checkpoints_of_other_settings_or_unreadable(tmp_path, capsys):
    import torch
    fp32 = spec(seeds=[0, 1], overrides={"train": {"bf16": False}})
    bf16 = spec(seeds=[0, 1], overrides={"train": {"bf16": True}})
    t0, t1 = G.trials(fp32)
    cache, parked = tmp_path / "cache", tmp_path / "parked"
    (cache / "t" / t0.id).mkdir(parents=True)
    torch.save({"step": 40, "extra": {"run_config": G.trial_config(bf16, t0).to_dict()}},
               cache / "t" / t0.id / "checkpoint.pt")             # a bf16 run under the fp32 grid's name
    (cache / "t" / t1.id).mkdir(parents=True)
    (cache / "t" / t1.id / "checkpoint.pt").write_bytes(b"version https://git-lfs...")  # not a checkpoint
    assert G.park(fp32, tmp_path / "results", cache, parked)["parked"] == {}
    err = capsys.readouterr().out
    assert "train.bf16: True in the checkpoint, False now" in err and f"{t1.id}/checkpoint.pt not used" in err
    assert not parked.exists()
    torch.save({"step": 40, "extra": {"run_config": G.trial_config(fp32, t0).to_dict()}},
               cache / "t" / t0.id / "checkpoint.pt")             # now the right settings
    assert G.park(fp32, tmp_path / "results", cache, parked)["parked"] == {t0.id: 40}
    assert G.unpark(bf16, [t0], tmp_path / "fresh", parked) == {}  # a grid with other settings takes nothing


def test_unpark_keeps_an_unusable_cache_checkpoint_aside(tmp_path, capsys):
    import torch
    fp32, bf16 = spec(seeds=[0], overrides={"train": {"bf16": False}}), spec(seeds=[0], overrides={"train": {"bf16": True}})
    (t0,) = G.trials(fp32)
    cache, parked = tmp_path / "cache", tmp_path / "parked"
    fake_checkpoint(parked / "t" / t0.id, 40, b"P")
    (cache / "t" / t0.id).mkdir(parents=True)
    torch.save({"step": 90, "extra": {"run_config": G.trial_config(bf16, t0).to_dict()}},
               cache / "t" / t0.id / "checkpoint.pt")             # 90 steps of a bf16 run: not resumable here
    assert G.unpark(fp32, [t0], cache, parked) == {t0.id: 40}
    (aside,) = [d for d in (cache / "t").iterdir() if d.name.startswith(f"{t0.id}.replaced-")]
    assert torch.load(aside / "checkpoint.pt", weights_only=True)["step"] == 90   # kept, not overwritten
    assert (cache / "t" / t0.id / "advantage_stage.pt").read_bytes() == b"P"
    assert f"kept as {aside}" in capsys.readouterr().out


def test_a_trial_folder_made_on_other_data_is_kept_aside_and_the_trial_starts_again(tmp_path, capsys):
    """As a parked trial from another kind of processor: the same recipe, other arrays. run_trial (what each
    Ray worker calls) does not continue it: the folder is renamed, the trial trains from step 0 on this data."""
    import torch

    from cgm_lite.experiments.pipeline import train_agent
    spec = G.spec_from_dict({"datasets": ["hopper-medium-replay"], "algos": ["bc"], "updates": 4, "eval_every": 4,
                             "eval_episodes": 1, "dataset_size": 3000}, "t")
    trial = G.trials(spec)[0]
    here = load_dataset("hopper-medium-replay", size=3000, progress=False)
    there = load_dataset("hopper-medium-replay", size=3000, progress=False)
    there.observations[5, 0] += 1e-3
    folder = tmp_path / "cache" / "t" / trial.id
    train_agent(there, "bc", G.trial_config(spec, trial).override({"train": {"steps": 2}}), out_dir=folder,
                progress=False, eval_every=2, eval_episodes=1)
    (tmp_path / "results" / "t").mkdir(parents=True)
    r = G.run_trial(spec.to_dict(), {"dataset": trial.dataset, "algo": "bc", "variant": "full", "seed": 0},
                    str(tmp_path / "results" / "t"), str(tmp_path / "cache" / "t"))
    aside = [p for p in (tmp_path / "cache" / "t").iterdir() if p.name.startswith(f"{trial.id}.other-data-")]
    assert len(aside) == 1 and torch.load(aside[0] / "checkpoint.pt", weights_only=True)["step"] == 2
    assert "not continued (its checkpoint was trained on arrays" in capsys.readouterr().out
    assert r["updates"] == 4 and [p["step"] for p in r["curve"]] == [4]  # from 0, not on top of the 2 steps
    assert r["dataset_arrays"] == dataset_arrays_hash(here) != dataset_arrays_hash(there)


def test_grid_park_command_says_what_it_parked(tmp_path):
    s = G.load_spec(TINY)
    t = G.trials(s)[0]
    fake_checkpoint(tmp_path / "cache" / s.name / t.id, 25)
    out = subprocess.run(grid_cmd(tmp_path, "--park"), capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert f"[grid] parked {t.id} at step 25" in out.stdout and "1 trial(s) parked in" in out.stdout
    assert (tmp_path / "parked" / s.name / t.id / "checkpoint.pt").exists()
    bad = subprocess.run(grid_cmd(tmp_path, "--park", "--only", "seed=0"), capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert bad.returncode != 0 and "it takes no --only or --address" in bad.stderr


# ---- the tiny grid on Ray ----

def grid_cmd(tmp_path, *extra):
    return [sys.executable, "-m", "cgm_lite", "grid", str(TINY), "--results", str(tmp_path / "results"),
            "--cache", str(tmp_path / "cache"), "--parked", str(tmp_path / "parked"), *extra]


def ray_pids() -> set[int]:
    out = subprocess.run(["pgrep", "-af", "raylet|gcs_server|ray::"], capture_output=True, text=True).stdout
    return {int(ln.split()[0]) for ln in out.splitlines() if "<defunct>" not in ln and "pgrep" not in ln}


def ray_processes(before: set[int], wait: float = 15.0) -> list[int]:
    """Ray processes started since ``before`` and still running (another grid on the machine is not ours;
    exited ones, <defunct>, are waited for only)."""
    def parent(pid):
        try:
            return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            return -1

    deadline = time.time() + wait
    while True:  # a worker started meanwhile by a raylet that was already running is not ours either
        left = sorted(pid for pid in ray_pids() - before if parent(pid) not in before)
        if not left or time.time() > deadline:
            return left
        time.sleep(0.5)


def test_the_tiny_grid_runs_resumes_and_aggregates(tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    results = tmp_path / "results" / "tiny"
    before = ray_pids()
    # 1. interrupt (Ctrl-C) once the first result is written
    # started with SIGINT ignored, as a pytest-xdist worker or a background job passes it on: the grid must
    # still stop on Ctrl-C
    p = subprocess.Popen(grid_cmd(tmp_path, "--max-concurrent", "2"), stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, env=env, cwd=ROOT,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    deadline = time.time() + 480  # ~1 min on idle cores; generous, for a machine whose cores are busy
    while time.time() < deadline and not list(results.glob("*__seed*.json")) and p.poll() is None:
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    out1 = p.communicate(timeout=60)[0]
    assert p.returncode == 130, out1
    first = {f.name: (f.stat().st_mtime_ns, f.read_text()) for f in results.glob("*__seed*.json")}
    assert 1 <= len(first) < 4, out1
    assert "interrupted" in out1
    assert not ray_processes(before), "Ray processes left after Ctrl-C"
    # 2. the same command finishes only what is missing
    out2 = subprocess.run(grid_cmd(tmp_path), capture_output=True, text=True, env=env, cwd=ROOT, timeout=480)
    assert out2.returncode == 0, out2.stdout + out2.stderr
    assert f"[grid] tiny: 4 trials, {len(first)} done, {4 - len(first)} to run" in out2.stdout
    files = sorted(results.glob("*__seed*.json"))
    assert len(files) == 4
    for f in files:
        if f.name in first:  # a finished trial is never recomputed
            assert (f.stat().st_mtime_ns, f.read_text()) == first[f.name]
        r = json.loads(f.read_text())
        assert r["updates"] == 50 and r["curve"][-1]["step"] == 50 and len(r["curve"]) == 1
        assert r["score"]["normalized_mean"] == r["curve"][-1]["normalized_mean"]
        assert set(r["versions"]) >= {"cgm_lite", "torch", "mujoco"} and len(r["dataset_fingerprint"]) == 12
        small = load_dataset(r["trial"]["dataset"], size=3000, progress=False)
        assert r["dataset_arrays"] == dataset_arrays_hash(small) != r["dataset_fingerprint"]
    assert not ray_processes(before), "Ray processes left after the grid"
    # 3. the table
    res = subprocess.run([sys.executable, "-m", "cgm_lite", "results", str(TINY), "--results",
                          str(tmp_path / "results")], capture_output=True, text=True, env=env, cwd=ROOT)
    assert res.returncode == 0 and "| hopper-medium-replay |" in res.stdout and "(2/2)" in res.stdout
    assert (results / "table.md").exists() and (results / "table.csv").exists()
    # 4. running it once more does nothing
    again = subprocess.run(grid_cmd(tmp_path), capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert "4 trials, 4 done, 0 to run" in again.stdout
