"""The results store read back: curves over seeds, curve scores, env averages, Table 3 with bold bests."""
import json

import numpy as np
import pytest

from cgm_lite.experiments import grid as G
from cgm_lite.experiments import results as R


def write(folder, ds, algo, seed, curve_means, variant="full"):
    t = G.Trial(ds, algo, variant, seed)
    curve = [{"step": 10 * (i + 1), "normalized_mean": m, "normalized_std": 0.0} for i, m in enumerate(curve_means)]
    r = {"format": G.RESULT_FORMAT, "trial": {"dataset": ds, "algo": algo, "variant": variant, "seed": seed},
         "id": t.id, "curve": curve, "score": {"normalized_mean": curve_means[-1]}}
    (folder / f"{t.id}.json").write_text(json.dumps(r))


@pytest.fixture
def store(tmp_path):
    spec = G.spec_from_dict({"datasets": ["hopper-medium", "hopper-medium-replay", "walker2d-medium"],
                             "algos": ["cgm", "dt"], "seeds": [0, 1], "updates": 20}, "s")
    folder = tmp_path / "s"
    folder.mkdir()
    write(folder, "hopper-medium", "cgm", 0, [10.0, 20.0])
    write(folder, "hopper-medium", "cgm", 1, [30.0, 40.0])
    write(folder, "hopper-medium", "dt", 0, [5.0, 50.0])
    write(folder, "hopper-medium-replay", "cgm", 0, [1.0, 2.0, 3.0])  # a longer curve: only shared steps
    write(folder, "walker2d-medium", "dt", 1, [7.0, 8.0])
    return spec, tmp_path


def test_curve_stats_mean_and_std_over_seeds_by_hand(store):
    spec, root = store
    res = R.load_results(spec, root)
    assert len(res) == 5
    c = R.curve_stats(res, "hopper-medium", "cgm")
    assert c["n"] == 2 and c["steps"].tolist() == [10, 20]
    assert c["mean"].tolist() == [20.0, 30.0] and c["std"].tolist() == [10.0, 10.0]  # (10, 30), (20, 40)
    assert R.curve_stats(res, "hopper-medium", "act") is None


def test_curve_stats_of_the_success_rate_in_percent(tmp_path):
    spec = G.spec_from_dict({"datasets": ["pointmaze-medium"], "algos": ["cgm", "dt"], "seeds": [0, 1],
                             "updates": 20}, "m")
    (tmp_path / "m").mkdir()
    for seed, rates in ((0, (0.2, 1.0)), (1, (0.6, 0.5))):
        write(tmp_path / "m", "pointmaze-medium", "cgm", seed, [1.0, 2.0])
        r = json.loads((tmp_path / "m" / f"pointmaze-medium__cgm__seed{seed}.json").read_text())
        for p, rate in zip(r["curve"], rates):
            p["success_rate"] = rate
        (tmp_path / "m" / f"pointmaze-medium__cgm__seed{seed}.json").write_text(json.dumps(r))
    write(tmp_path / "m", "pointmaze-medium", "dt", 0, [3.0, 4.0])   # no success rate recorded
    res = R.load_results(spec, tmp_path)
    c = R.curve_stats(res, "pointmaze-medium", "cgm", metric="success_rate")
    assert c["n"] == 2 and c["mean"] == pytest.approx([40.0, 75.0]) and c["std"] == pytest.approx([20.0, 25.0])
    assert R.curve_stats(res, "pointmaze-medium", "cgm")["mean"] == pytest.approx([1.0, 2.0])
    with pytest.raises(ValueError, match="without 'success_rate'"):
        R.curve_stats(res, "pointmaze-medium", "dt", metric="success_rate")
    with pytest.raises(ValueError, match="metric must be one of"):
        R.curve_stats(res, "pointmaze-medium", "cgm", metric="return")


def test_curve_score_is_the_mean_of_the_last_points():
    curve = [{"normalized_mean": v} for v in (1.0, 50.0, 2.0, 4.0, 6.0)]
    assert R.curve_score(curve, last=3) == pytest.approx(4.0)
    assert R.curve_score(curve, last=10) == pytest.approx(12.6)
    with pytest.raises(ValueError, match="no points"):
        R.curve_score([])
    with pytest.raises(ValueError, match="last must be"):
        R.curve_score(curve, last=0)


def test_curve_score_markdown_puts_the_last_point_beside_the_last_four(store):
    spec, root = store
    folder = root / spec.name
    write(folder, "hopper-medium", "dt", 1, [10.0, 0.0, 20.0, 30.0, 2.0])  # last 4: (0 + 20 + 30 + 2) / 4 = 13
    lines = R.curve_score_markdown(spec, results_root=root).splitlines()
    assert lines[0] == "| dataset: last point / mean of the last 4 (seeds) | cgm | dt |"
    # hopper-medium cgm: last points 20, 40 -> 30; whole curves (2 points each) 15, 35 -> 25
    # dt: last points 50, 2 -> 26; curve scores 27.5, 13 -> 20.25 (shown 20.2)
    assert lines[2] == "| hopper-medium | 30.0 / 25.0 (2) | 26.0 / 20.2 (2) |"
    assert lines[3:] == ["| hopper-medium-replay | 3.0 / 2.0 (1) | — |", "| walker2d-medium | — | 8.0 / 7.5 (1) |"]
    lines = R.curve_score_markdown(spec, ["dt"], root, last=1).splitlines()   # one column, the last point twice
    assert lines[0] == "| dataset: last point / mean of the last 1 (seeds) | dt |" and lines[2] == "| hopper-medium | 26.0 / 26.0 (2) |"
    with pytest.raises(ValueError, match=r"column 'iql' is not in grid 's'; its columns: cgm, dt"):
        R.curve_score_markdown(spec, ["dt", "iql"], root)


def test_env_averages_need_every_dataset_of_the_env(store):
    spec, root = store
    cgm = R.env_averages(spec, "cgm", root)
    # hopper: medium (20+40)/2 = 30 and medium-replay 3 -> 16.5; walker2d: its one dataset has no cgm
    # seeds: the fewest any of its datasets finished (medium has 2, medium-replay 1; walker2d-medium none)
    assert cgm["hopper"] == {"mean": pytest.approx(16.5), "datasets": 2, "of": 2, "seeds": 1}
    assert cgm["walker2d"] == {"mean": None, "datasets": 0, "of": 1, "seeds": 0}
    dt = R.env_averages(spec, "dt", root)
    assert dt["hopper"]["mean"] is None and dt["walker2d"]["mean"] == pytest.approx(8.0)
    with pytest.raises(ValueError, match=r"column 'iql' is not in grid 's'; its columns: cgm, dt"):
        R.env_averages(spec, "iql", root)


def test_env_markdown_is_table_6_for_every_column(store):
    spec, root = store
    lines = R.env_markdown(spec, root).splitlines()
    assert lines[:2] == ["| env | cgm | dt |", "|---|---|---|"]
    # hopper: cgm (30 + 3) / 2, its medium-replay on 1 of the 2 planned seeds; dt lacks medium-replay;
    # walker2d: only dt (8, seed 1 alone); "all" needs every env
    assert lines[2:] == ["| hopper | 16.5 (1/2) | — |", "| walker2d | — | 8.0 (1/2) |",
                         "| all | — | — |"]  # alone: no bold
    folder = root / spec.name
    write(folder, "hopper-medium-replay", "dt", 0, [4.0, 6.0])   # dt hopper: (50 + 6) / 2 = 28
    write(folder, "hopper-medium-replay", "cgm", 1, [5.0, 7.0])  # cgm hopper: (30 + (3 + 7) / 2) / 2 = 17.5
    write(folder, "walker2d-medium", "cgm", 0, [9.0, 0.5])       # cgm walker2d: 0.5
    lines = R.env_markdown(spec, root).splitlines()
    # every cgm hopper dataset now has both seeds: no mark; "all" carries the fewest over its envs
    assert lines[2:] == ["| hopper | 17.5 | **28.0 (1/2)** |", "| walker2d | 0.5 (1/2) | **8.0 (1/2)** |",
                         "| all | 9.0 (1/2) | **18.0 (1/2)** |"]


def test_best_per_row_marks_ties_and_skips_missing():
    assert R.best_per_row({"a": 1.0, "b": 3.0, "c": 3.0, "d": None}) == {"b", "c"}
    assert R.best_per_row({"a": None}) == set()
    assert R.best_per_row({"a": 2.0, "b": None}) == set()  # one score: the best of nothing


def test_table3_marks_our_best_and_the_published_best_apart(store, tmp_path):
    spec, root = store
    pub = tmp_path / "pub.json"
    pub.write_text(json.dumps({"sources": {"bc": "x", "dt": "y"},
                               "scores": {"hopper-medium": {"bc": 60.0, "dt": 50.0}}}))
    lines = R.table3_markdown(spec, root, pub).splitlines()
    assert lines[0] == "| dataset | ours: cgm | ours: dt | published: bc | published: dt |"
    # hopper-medium: cgm 30.0 (2 seeds) < dt 50.0 (1 seed); published bc 60 > dt 50
    assert lines[2] == "| hopper-medium | 30.0 ± 10.0 (2/2) | **50.0 (1/2)** | **60.0** | 50.0 |"
    assert lines[3] == "| hopper-medium-replay | 3.0 (1/2) | — | — | — |"
    assert not any("†" in x for x in lines)
    # seed 1 of hopper-medium cgm on recorded arrays, seed 0 without (an older result): two kinds of data
    p = root / "s" / "hopper-medium__cgm__seed1.json"
    p.write_text(json.dumps(json.loads(p.read_text()) | {"dataset_arrays": "abc", "cpu": "AMD EPYC"}))
    assert R.data_kinds(R.load_results(spec, root))[("hopper-medium", "cgm")] == {"abc", "CPU not recorded"}
    lines = R.table3_markdown(spec, root, pub).splitlines()
    assert lines[2] == "| hopper-medium | 30.0 ± 10.0 (2/2) † | **50.0 (1/2)** | **60.0** | 50.0 |"
    assert lines[-1].startswith("† its seeds trained on the arrays of more than one kind of processor")
    p0 = root / "s" / "hopper-medium__cgm__seed0.json"
    p0.write_text(json.dumps(json.loads(p0.read_text()) | {"dataset_arrays": "abc"}))  # the same arrays: one kind
    assert "†" not in R.table3_markdown(spec, root, pub)


def test_an_ablation_table_without_published_columns(tmp_path):
    spec = G.spec_from_dict({"datasets": ["hopper-medium", "walker2d-medium"], "algos": ["cgm"],
                             "variants": ["full", "a"], "seeds": [0], "updates": 20}, "ab")
    (tmp_path / "ab").mkdir()
    write(tmp_path / "ab", "hopper-medium", "cgm", 0, [1.0, 20.0])
    write(tmp_path / "ab", "hopper-medium", "cgm", 0, [25.0], variant="a")
    write(tmp_path / "ab", "walker2d-medium", "cgm", 0, [7.0], variant="a")
    lines = R.table3_markdown(spec, tmp_path, published_path=None).splitlines()
    assert lines[0] == "| dataset | cgm | cgm-a |"  # the full model, then the variant; no "ours:", no published
    assert lines[2:] == ["| hopper-medium | 20.0 (1/1) | **25.0 (1/1)** |", "| walker2d-medium | — | 7.0 (1/1) |"]


def test_the_published_file_names_a_source_for_every_column():
    pub = R.published()
    cols = set(pub["sources"])
    assert {"bc", "iql", "cql", "dt", "tt"} <= cols
    for ds, row in pub["scores"].items():
        assert set(row) <= cols and all(np.isfinite(v) for v in row.values()), ds


# ---- the exercise of notebook 08

def reference_env_average(folder, env, column):
    """Written out for the test from the JSON files: seed-means per dataset, then the datasets."""
    from cgm_lite.data.regenerated import parse_name
    per = {}
    for p in folder.glob("*.json"):
        r = json.loads(p.read_text())
        t = G.Trial(**r["trial"])
        if parse_name(t.dataset)[0] == env and t.column == column:
            per.setdefault(t.dataset, []).append(r["score"]["normalized_mean"])
    planned = {"hopper": 2, "walker2d": 1}[env]
    return float(np.mean([np.mean(v) for v in per.values()])) if len(per) == planned else None


def test_the_env_average_checker_passes_a_right_answer_and_names_mistakes(store, capsys):
    from cgm_lite.exercises.experiments import check_env_average
    spec, root = store
    write(root / "s", "hopper-medium-replay", "dt", 0, [9.0, 10.0])  # hopper dt: (50 + 10) / 2 = 30
    write(root / "s", "hopper-medium-replay", "dt", 1, [80.0, 70.0])  # now (50 + 40) / 2 = 45; pooled 43.3
    check_env_average.strict(reference_env_average, spec, "dt", root)
    assert "Correct for every env of 's': hopper 45.0, walker2d 8.0" in capsys.readouterr().out

    def pooled(folder, env, column):
        xs = [json.loads(p.read_text())["score"]["normalized_mean"] for p in folder.glob(f"{env}-*__{column}__*")]
        return float(np.mean(xs)) if env == "hopper" else reference_env_average(folder, env, column)
    with pytest.raises(AssertionError, match=r"hopper / dt: you gave 43.333.*pools every seed"):
        check_env_average.strict(pooled, spec, "dt", root)

    def best_point(folder, env, column):
        return 47.5 if env == "hopper" else 8.0  # best points: (50 + (10 + 80) / 2) / 2 = 47.5
    with pytest.raises(AssertionError, match=r"best point of each curve"):
        check_env_average.strict(best_point, spec, "dt", root)

    def always(folder, env, column):
        return 8.0
    with pytest.raises(AssertionError, match=r"hopper / dt: you gave 8.000, not the store's average"):
        check_env_average.strict(always, spec, "dt", root)

    # cgm has no walker2d-medium trial: None expected there
    with pytest.raises(AssertionError, match=r"walker2d: 0 of its 1 datasets have a finished cgm trial.*return None"):
        check_env_average.strict(lambda f, e, c: reference_env_average(f, e, c) if e == "hopper" else 3.0, spec, "cgm", root)

    def stub(folder, env, column):
        raise NotImplementedError()
    with pytest.raises(AssertionError, match="env_average is not written yet"):
        check_env_average.strict(stub, spec, "dt", root)


def test_success_markdown_by_hand(tmp_path):
    spec = G.spec_from_dict({"datasets": ["pointmaze-umaze", "pointmaze-medium"], "algos": ["cgm", "dt"],
                             "seeds": [0, 1], "updates": 20}, "m")
    folder = tmp_path / "m"
    folder.mkdir()
    write(folder, "pointmaze-umaze", "cgm", 0, [10.0, 60.0])
    write(folder, "pointmaze-umaze", "cgm", 1, [10.0, 20.0])
    write(folder, "pointmaze-umaze", "dt", 0, [5.0, 6.0])
    for seed, rate in ((0, 0.8), (1, 0.4)):  # the cgm trials recorded success; the dt one did not
        p = folder / f"pointmaze-umaze__cgm__seed{seed}.json"
        r = json.loads(p.read_text())
        r["score"]["success_rate"] = rate
        p.write_text(json.dumps(r))
    rows = R.success_markdown(spec, tmp_path).strip().splitlines()
    assert rows[2] == "| pointmaze-umaze | cgm | 2/2 | 60 ± 20 % | 40.0 ± 20.0 |"  # (80, 40) and (60, 20)
    assert rows[3] == "| pointmaze-umaze | dt | 1/2 | not recorded | 6.0 |"  # one seed: no spread shown
    assert len(rows) == 4  # pointmaze-medium has no finished trial: no row
    empty = G.spec_from_dict({"datasets": ["pointmaze-large"], "algos": ["bc"], "seeds": [0], "updates": 5}, "e")
    (tmp_path / "e").mkdir()
    assert "(no trial finished yet)" in R.success_markdown(empty, tmp_path)


def test_paired_scores_keeps_only_the_trials_both_grids_finished(store):
    spec, root = store
    other = G.spec_from_dict({"datasets": ["hopper-medium", "walker2d-medium"], "algos": ["cgm", "dt", "bc"],
                              "seeds": [0, 1], "updates": 20, "overrides": {"train": {"bf16": False}}}, "o")
    (root / "o").mkdir()
    write(root / "o", "hopper-medium", "cgm", 1, [0.0, 35.0])      # shared with s
    write(root / "o", "walker2d-medium", "dt", 1, [9.0, 6.0])      # shared with s
    write(root / "o", "walker2d-medium", "cgm", 0, [1.0, 1.0])     # only in o
    for name, fp in (("s", "x"), ("o", "y")):                     # another dataset for one pair
        p = root / name / "walker2d-medium__dt__seed1.json"
        r = json.loads(p.read_text())
        p.write_text(json.dumps(r | {"dataset_fingerprint": fp}))
    rows = R.paired_scores(spec, other, root)
    assert [(r["id"], r["column"], r["seed"], r["a"], r["b"], r["settings"], r["same_data"]) for r in rows] == [
        ("hopper-medium__cgm__seed1", "cgm", 1, 40.0, 35.0, ["train.bf16"], False),   # no fingerprints
        ("walker2d-medium__dt__seed1", "dt", 1, 8.0, 6.0, ["train.bf16"], False)]
    for name, fp, arrays in (("s", "x", "a1"), ("o", "x", "a2")):  # one recipe, other arrays: not the same data
        p = root / name / "walker2d-medium__dt__seed1.json"
        p.write_text(json.dumps(json.loads(p.read_text()) | {"dataset_fingerprint": fp, "dataset_arrays": arrays}))
    assert [r["same_data"] for r in R.paired_scores(spec, other, root)] == [False, False]
    p = root / "o" / "walker2d-medium__dt__seed1.json"
    p.write_text(json.dumps(json.loads(p.read_text()) | {"dataset_arrays": "a1"}))
    assert [r["same_data"] for r in R.paired_scores(spec, other, root)] == [False, True]
    r = json.loads(p.read_text())
    p.write_text(json.dumps({k: v for k, v in r.items() if k != "dataset_arrays"}))  # older results: not known
    assert [r["same_data"] for r in R.paired_scores(spec, other, root)] == [False, None]
    write(root / "s", "hopper-medium", "bc", 0, [3.0]), write(root / "o", "hopper-medium", "bc", 0, [3.5])
    d = {k: v for k, v in spec.to_dict().items() if k != "name"} | {"algos": ["cgm", "dt", "bc"]}
    with_bc = G.spec_from_dict(d, "s")
    bc = [r for r in R.paired_scores(with_bc, other, root) if r["column"] == "bc"]
    assert bc[0]["settings"] == []                                  # BC trains in fp32 in both recipes
    longer = G.spec_from_dict({"datasets": ["hopper-medium"], "algos": ["cgm"], "seeds": [0], "updates": 40}, "l")
    with pytest.raises(ValueError, match=r"differ in updates \(20 / 40\); only their config overrides"):
        R.paired_scores(spec, longer, root)


def probe_run(grid, run, seed, own, consts, refits, success=None, dataset=None):
    """One probe record as scripts/ae_conditioning.py writes it (only the fields probe_markdown reads)."""
    def row(asked, score, constant, i):
        x = {"asked": asked, "constant": constant, "normalized_mean": score}
        return x | ({"success_rate": success[i]} if success else {})
    res = [row("c(s)", own, False, 0)] + [row(f"label q{q:g}", v, True, 1 + i) for i, (q, v) in enumerate(consts)]
    res += [row(f"c(s) sigma2={s2:g}", v, False, 1 + len(consts) + i) for i, (s2, v) in enumerate(refits)]
    return {"grid": grid, "run": run, "dataset": dataset or run.split("__")[0], "eval_seed": seed,
            "sigma2_as_trained": 0.98, "results": res}


def test_probe_markdown_by_hand():
    store = {"named_in_advance": {"sigma2": 0.7, "when": "then", "named_after": ["mazes/pointmaze-a__cgm__seed0"]},
             "runs": [
        probe_run("mazes", "pointmaze-a__cgm__seed0", 100, 8.0, [(0.5, 1.0), (0.75, 9.0)], [(0.5, 7.0), (0.7, 10.0)],
                  success=[0.8, 0.2, 0.6, 0.8, 1.0], dataset="pointmaze-umaze"),
        probe_run("table3", "hopper-x__cgm__seed0", 100, 10.0, [(0.5, 90.0)], [(0.5, 78.0), (0.7, 76.0)],
                  dataset="hopper-medium-expert"),
        probe_run("table3", "hopper-x__cgm__seed0", 200, 20.0, [(0.5, 80.0)], [(0.7, 81.0)], dataset="hopper-medium-expert"),
        probe_run("mazes", "pointmaze-b__cgm__seed0", 100, 0.0, [(0.5, 0.0)], [(0.5, 0.0), (0.7, 0.0)],
                  dataset="pointmaze-large"),
        probe_run("mazes", "pointmaze-c__cgm__seed0", 100, 5.0, [(0.02, 6.0)], [(0.5, 2.0), (0.7, 3.0)],
                  dataset="pointmaze-umaze"),
        probe_run("mazes", "pointmaze-d__cgm__seed0", 100, 5.0, [(0.5, 6.0)], [(0.5, 2.0)], dataset="pointmaze-medium")]}
    lines = R.probe_markdown(store).splitlines()
    assert lines[0] == "| trial | reset seeds | c(s) as trained | best constant ask | c(s) sigma2 0.5 | c(s) sigma2 0.7 |"
    assert lines[2] == ("| mazes/pointmaze-a__cgm__seed0 (sigma2 0.7 chosen on it) | 100+ | 8.0, 80 % | "
                        "9.0, 60 % (75 % label) | 7.0, 80 % | **10.0, 100 %** |")
    assert lines[3] == "| table3/hopper-x__cgm__seed0 | 100+ | 10.0 | **90.0** (50 % label) | 78.0 | 76.0 |"
    assert lines[4] == "| table3/hopper-x__cgm__seed0 | 200+ | 20.0 | 80.0 (50 % label) | — | **81.0** |"  # no 0.5
    assert lines[5] == "| mazes/pointmaze-b__cgm__seed0 | 100+ | 0.0 | 0.0 (50 % label) | 0.0 | 0.0 |"  # ties: no bold
    assert lines[9] == "c(s) as trained: sigma2 = 0.98 in every run."
    # per env, only trials it was not chosen on: hopper 76 - 10 = +66, 81 - 20 = +61; pointmaze c: 3 - 5 = -2
    # (b: every ask ties, d: no 0.7 refit: named, not counted)
    assert lines[11].startswith("sigma2 = 0.7, named in advance (then) after 1 trial, against c(s) as trained")
    assert lines[12:] == [
        "- hopper: 2 probes of 1 trial, higher on 2, lower on 0, level on 0; +63.5 points on average "
        "(from +61.0 to +66.0)",
        "- pointmaze: 1 probe of 1 trial, higher on 0, lower on 1, level on 0; -2.0 points on average "
        "(from -2.0 to -2.0); not counted (every ask scores the same): mazes/pointmaze-b__cgm__seed0 (100+); "
        "not counted (no sigma2 0.7 refit): mazes/pointmaze-d__cgm__seed0 (100+)"]


def test_probe_markdown_refuses_a_store_it_cannot_read():
    with pytest.raises(ValueError, match="at least one run"):
        R.probe_markdown({"runs": []})
    run = probe_run("table3", "hopper-x__cgm__seed0", 100, 10.0, [(0.5, 90.0)], [])
    run["results"] = run["results"][1:]  # no c(s) row
    with pytest.raises(ValueError, match="hopper-x__cgm__seed0.*lacks its c\\(s\\) row"):
        R.probe_markdown({"runs": [run]})
    no_choice = R.probe_markdown({"runs": [probe_run("table3", "hopper-x__cgm__seed0", 100, 10.0, [(0.5, 9.0)], [])]})
    assert "named in advance" not in no_choice and "chosen on it" not in no_choice


def test_posture_markdown_by_hand():
    def p(dist, still, pitch, z, lean=None):
        return {"episodes": 2, "distance_mean": sum(dist) / 2, "distance_min": min(dist), "distance_max": max(dist),
                "still": still, "on_back": int(max(pitch) > 1.6), "pitch_mean": sum(pitch) / 2, "pitch_min": min(pitch), "pitch_max": max(pitch),
                "rootz_mean": z} | ({} if lean is None else {"opening_lean_mean": sum(lean) / 2, "opening_lean_min": min(lean),
                                                              "opening_lean_max": max(lean)})
    store = {"runs": [{"grid": "g", "run": "hc__bc__seed0", "dataset": "hc", "eval_seed": 100, "normalized_mean": 27.046}
                      | p([-0.04, 0.02], 2, [0.01, 0.03], -0.1458, [-0.2104, -0.19])],
             "data": {"hc": p([70.0, 80.0], 0, [0.5, 0.9], -0.14)
                      | {"parts": {"expert (e.npz)": p([90.0, 100.0], 0, [0.1, 0.2], 1.2, [-0.18, -0.17])}}}}
    lines = R.posture_markdown(store).splitlines()
    assert len(lines) == 5 and lines[1] == "|---|---|---|---|---|---|---|---|---|"
    # a data entry written before the opening lean was recorded shows a dash there
    assert lines[2] == "| hc: the data's own episodes | — | — | 75.0 (70.0 - 80.0) | 0 of 2 | 0 | 0.70 (0.50 - 0.90) | — | -0.140 |"
    assert lines[3] == ("| hc: the data's expert (e.npz) part | — | — | 95.0 (90.0 - 100.0) | 0 of 2 | 0 | 0.15 (0.10 - 0.20) | "
                        "-0.175 (-0.180 - -0.170) | 1.200 |")
    # 27.046 shows as the grid's 27.0; -0.01 m as 0.0, not -0.0
    assert lines[4] == ("| g/hc__bc__seed0 | 100+ | 27.0 | 0.0 (0.0 - 0.0) | 2 of 2 | 0 | 0.02 (0.01 - 0.03) | "
                        "-0.200 (-0.210 - -0.190) | -0.146 |")
    with pytest.raises(ValueError, match="at least one run"):
        R.posture_markdown({"runs": []})


def test_diagnosis_markdown_by_hand():
    store = {"runs": [{"variant": "recipe", "changes": {}, "seed": 0, "peak": 44.614, "last": 1.862,
                       "curve": [{"step": 2500, "normalized_mean": 42.135}, {"step": 5000, "normalized_mean": 44.614}],
                       "same_as_table3": True, "weights": {"expert_share": 0.599, "top_1pct_share": 0.297, "at_clip": 0.0028}},
                      {"variant": "beta 1", "changes": {"iql": {"beta": 1.0}}, "seed": 1, "peak": 61.06, "last": -0.04,
                       "curve": [{"step": 2500, "normalized_mean": 61.06}, {"step": 5000, "normalized_mean": -0.04}],
                       "same_as_table3": None}]}
    lines = R.diagnosis_markdown(store).splitlines()
    assert len(lines) == 4 and lines[1] == "|---|---|---|---|---|---|---|---|---|---|"
    assert lines[2] == "| recipe | none (the grids' recipe) | 0 | 42 45 | 44.6 | 1.9 | 60% | 30% | 0.3% | yes |"
    # -0.04: no "-0"; no weights recorded: dashes
    assert lines[3] == "| beta 1 | iql.beta = 1.0 | 1 | 61 0 | 61.1 | 0.0 | — | — | — | — |"
    store["runs"][1]["curve"][0]["normalized_mean"] = 0.0  # a plain 0 stays "0"
    assert R.diagnosis_markdown(store).splitlines()[3].startswith("| beta 1 | iql.beta = 1.0 | 1 | 0 0 |")
    with pytest.raises(ValueError, match="at least one run"):
        R.diagnosis_markdown({"runs": []})


def test_plain_drops_the_sign_of_a_zero_only():
    assert [R.plain(x, 1) for x in (-0.04, -0.0, 0.04, -0.06, -10.04, 3.25)] == ["0.0", "0.0", "0.0", "-0.1", "-10.0", "3.2"]
    assert [R.plain(x, 0) for x in (-0.4, -0.6, 0.0, 44.6)] == ["0", "-1", "0", "45"]
