"""Reading the results store: the paper's tables and figures from a grid's finished trials.

    from cgm_lite.experiments import results as R
    spec = R.load_spec("experiments/table3.toml")
    R.table3_markdown(spec)                   # Table 3: ours (mean +- std over seeds) beside published
    R.curve_stats(R.load_results(spec), "walker2d-medium-replay", "cgm")   # Fig. 6: mean / std per step
    R.env_averages(spec, "cgm-noae")          # Table 6 / 7: the average over each env's datasets
    R.env_markdown(spec)                      # ... for every column of the grid, as one table
    R.curve_score_markdown(spec)              # the last point beside the mean of the last 4, per cell
    R.paired_scores(R.load_spec("experiments/table3_bf16.toml"), spec)   # the trials two grids share

Everything here reads ``data/results/<spec>/`` (what :mod:`cgm_lite.experiments.grid` writes) and
``data/published.json`` (published D4RL numbers of the paper's baselines, with their sources); nothing
trains. Notebook 08 and README's tables are built from these functions.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from cgm_lite.data.regenerated import ROOT, parse_name
from cgm_lite.experiments.grid import (GROWABLE, RESULTS_ROOT, GridSpec, Trial, cell_scores, columns, load_spec,
                                      mean_pm_std, mean_std, read_result, trial_config, trials)
from cgm_lite.utils import check_arg

__all__ = ["load_spec", "published", "load_results", "curve_stats", "curve_score", "env_averages",
           "best_per_row", "curve_score_markdown", "table3_markdown", "env_markdown", "success_markdown", "paired_scores", "probe_markdown"]

PUBLISHED_FILE = ROOT / "data" / "published.json"
PROBE_FILE = RESULTS_ROOT / "ae_conditioning.json"  # what scripts/ae_conditioning.py writes
POSTURE_FILE = RESULTS_ROOT / "rollout_posture.json"  # what scripts/rollout_posture.py writes
IQL_DIAGNOSIS_FILE = RESULTS_ROOT / "iql_diagnosis.json"  # what scripts/iql_diagnosis.py writes

CURVE_METRICS = {"normalized_mean": 1.0, "success_rate": 100.0}  # curve_stats' metrics and their scale


def published(path: str | Path = PUBLISHED_FILE) -> dict:
    """The published scores: {"scores": {dataset: {algo: score}}, "sources": {algo: text}, ...}."""
    return json.loads(Path(path).read_text())


def load_results(spec: GridSpec, results_root: str | Path = RESULTS_ROOT) -> dict[str, dict]:
    """{trial id: result} for the finished trials of ``spec`` (missing ones are absent), in grid order."""
    folder = Path(results_root) / spec.name
    found = {t.id: read_result(folder / f"{t.id}.json") for t in trials(spec)}
    return {k: v for k, v in found.items() if v is not None}


def curve_stats(results: dict[str, dict], dataset: str, column: str, metric: str = "normalized_mean") -> dict | None:
    """The learning curve of one (dataset, column) over its seeds: {"steps", "mean", "std", "n"} with mean
    and population std over seeds of ``metric`` at each evaluation step (the paper's Fig. 6 / 7 draw mean
    and a band). ``metric``: "normalized_mean" (the normalised score) or "success_rate" (the maze tests'
    share of episodes that reach the goal, in %). Only steps every seed reached are kept. ``None`` if no
    seed finished."""
    if metric not in CURVE_METRICS:
        raise ValueError(f"curve_stats: metric must be one of {sorted(CURVE_METRICS)}, got {metric!r}")
    wanted = {Trial(**r["trial"]) for r in results.values()}
    wanted = {t for t in wanted if t.dataset == dataset and t.column == column}
    curves = [r["curve"] for r in results.values() if Trial(**r["trial"]) in wanted]
    if not curves:
        return None
    missing = [p["step"] for c in curves for p in c if metric not in p]
    if missing:
        raise ValueError(f"curve_stats: {dataset} / {column} has evaluations without {metric!r} "
                         f"(steps {sorted(set(missing))[:5]}): only the maze tests record a success rate")
    steps = sorted(set.intersection(*({p["step"] for p in c} for c in curves)))
    scale = CURVE_METRICS[metric]
    y = np.array([[scale * next(p[metric] for p in c if p["step"] == s) for s in steps] for c in curves])
    return {"steps": np.array(steps), "mean": y.mean(0), "std": y.std(0), "n": len(curves)}


def curve_score(curve: list[dict], last: int = 4) -> float:
    """The mean normalised score of the last ``last`` points of a learning curve: a learning-curve-based
    score, less of a lottery than the last point alone when a curve swings between evaluations."""
    if not curve:
        raise ValueError("curve_score: the curve has no points")
    check_arg("last", last, integer=True, lo=1, what="how many of the curve's last points to average")
    return float(np.mean([p["normalized_mean"] for p in curve[-last:]]))


def check_column(spec: GridSpec, column: str) -> None:
    """Refuse a column the grid does not have, naming the ones it has."""
    if column not in columns(spec):
        raise ValueError(f"column {column!r} is not in grid {spec.name!r}; its columns: {', '.join(columns(spec))}")


def curve_score_markdown(spec: GridSpec, names: list[str] | None = None, results_root: str | Path = RESULTS_ROOT,
                         last: int = 4) -> str:
    """The last point beside the learning-curve score (:func:`curve_score`) of each (dataset, column) of a
    grid, as one table: a cell is "last point / mean of the last ``last`` points (seeds)", both the mean
    over the finished seeds; "—" where none finished. ``names``: the columns to show, in that order (None:
    every column of the grid). Where the two numbers of a cell disagree, the last point is more luck than
    method."""
    names = columns(spec) if names is None else list(names)
    for c in names:
        check_column(spec, c)
    results = load_results(spec, results_root)
    lines = [f"| dataset: last point / mean of the last {last} (seeds) | " + " | ".join(names) + " |",
             "|---" * (len(names) + 1) + "|"]
    for ds in spec.datasets:
        cells = []
        for c in names:
            rs = [r for r in results.values() if r["trial"]["dataset"] == ds and Trial(**r["trial"]).column == c]
            cells.append("—" if not rs else f"{np.mean([r['score']['normalized_mean'] for r in rs]):.1f} / "
                         f"{np.mean([curve_score(r['curve'], last) for r in rs]):.1f} ({len(rs)})")
        lines.append(f"| {ds} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def env_averages(spec: GridSpec, column: str, results_root: str | Path = RESULTS_ROOT) -> dict[str, dict]:
    """Table 6 / 7: per env, the mean over its datasets of the seed-mean score of ``column``:
    {env: {"mean": float | None, "datasets": done, "of": planned, "seeds": fewest}}. An env with a dataset
    still missing gets ``None`` (an average over part of an env's levels is not the paper's number).
    "seeds" is the fewest finished seeds of any of its datasets (0 while one has none): a mean whose
    "seeds" is below ``len(spec.seeds)`` stands on fewer seeds than the grid plans."""
    check_column(spec, column)
    cells = cell_scores(spec, results_root)
    out: dict[str, dict] = {}
    for ds in spec.datasets:
        env = parse_name(ds)[0]
        entry = out.setdefault(env, {"means": [], "of": 0, "seeds": []})
        entry["of"] += 1
        entry["seeds"].append(len(cells[(ds, column)]))
        mean, _ = mean_std(cells[(ds, column)])
        if mean is not None:
            entry["means"].append(mean)
    return {env: {"mean": float(np.mean(e["means"])) if len(e["means"]) == e["of"] else None,
                  "datasets": len(e["means"]), "of": e["of"], "seeds": min(e["seeds"])} for env, e in out.items()}


def paired_scores(a: GridSpec, b: GridSpec, results_root: str | Path = RESULTS_ROOT) -> list[dict]:
    """The trials two grids both finished (same dataset, algo, variant and seed; e.g. ``table3_bf16``
    against ``table3``, whose config overrides differ in the precision only): one row per trial, in
    ``a``'s grid order, {"id", "dataset", "column", "seed", "a", "b", "settings", "same_data"}: "a" / "b"
    the last-point normalised score in each grid; "settings" the config fields in which the two trials
    differ (["train.bf16"] for table3_bf16 against table3: the bf16 grid forces it for every algorithm, and
    BC's and IQL's losses stay fp32 whatever it says); "same_data": True where both recorded the same recipe fingerprint and the
    same ``dataset_arrays``, False where the recipe or the arrays differ, None where the recipe is the same
    but one of them recorded no array hash (older results: one recipe can give other arrays
    on another kind of processor, so "the same data" is then not known).
    Grids that differ in anything but their name, overrides and size (updates, evaluation, preset,
    dataset size) are refused: their scores are not a pair."""
    da, db = a.to_dict(), b.to_dict()
    diffs = [k for k in da if k not in ("name", "overrides", *GROWABLE) and da[k] != db.get(k)]
    if diffs:
        raise ValueError(f"paired_scores: grids {a.name!r} and {b.name!r} differ in "
                         + ", ".join(f"{k} ({da[k]!r} / {db.get(k)!r})" for k in diffs)
                         + "; only their config overrides may differ")
    ra, rb = load_results(a, results_root), load_results(b, results_root)
    rows = []
    for tid, r in ra.items():
        if tid not in rb:
            continue
        t = Trial(**r["trial"])
        # the same data: the same recipe and, where both record them, the same arrays
        fa, fb = r.get("dataset_fingerprint"), rb[tid].get("dataset_fingerprint")
        xa, xb = r.get("dataset_arrays"), rb[tid].get("dataset_arrays")
        rows.append({"id": tid, "dataset": t.dataset, "column": t.column, "seed": t.seed,
                     "a": r["score"]["normalized_mean"], "b": rb[tid]["score"]["normalized_mean"],
                     "settings": _differences(trial_config(a, t).to_dict(), trial_config(b, t).to_dict()),
                     "same_data": (fa is not None and fa == fb) and (None if xa is None or xb is None else xa == xb)})
    return rows


def _differences(x: dict, y: dict, prefix: str = "") -> list[str]:
    """The dotted names of the fields in which two nested config dicts differ."""
    out = []
    for k in sorted(set(x) | set(y)):
        vx, vy = x.get(k), y.get(k)
        if isinstance(vx, dict) and isinstance(vy, dict):
            out += _differences(vx, vy, f"{prefix}{k}.")
        elif vx != vy:
            out.append(f"{prefix}{k}")
    return out


def best_per_row(scores: dict[str, float | None]) -> set[str]:
    """The columns with the highest score of a row (ties all marked; missing scores ignored; none while
    fewer than two columns have a score: a lone number is the best of nothing)."""
    known = {k: v for k, v in scores.items() if v is not None}
    if len(known) < 2:
        return set()
    top = max(known.values())
    return {k for k, v in known.items() if v == top}


def table3_markdown(spec: GridSpec, results_root: str | Path = RESULTS_ROOT,
                    published_path: str | Path | None = PUBLISHED_FILE) -> str:
    """The Table 3 analogue: our columns (mean +- std over seeds, the value alone for one; done/planned)
    and the published ones, the best of ours and the best published in each row in bold (marked
    separately: two different datasets and scales). A cell whose seeds trained on arrays of more than one
    kind (:func:`data_kinds`) is marked with a dagger, explained under the table. ``published_path=None``:
    our columns only, without the "ours:" prefix (ablation II, whose variants have no published numbers)."""
    cells = cell_scores(spec, results_root)
    pub = {"sources": {}, "scores": {}} if published_path is None else published(published_path)
    mixed = {cell for cell, kinds in data_kinds(load_results(spec, results_root)).items() if len(kinds) > 1}
    ours = columns(spec)
    theirs = list(pub["sources"])
    head = ([f"ours: {c}" if theirs else c for c in ours] + [f"published: {c}" for c in theirs])
    lines = ["| dataset | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
    for ds in spec.datasets:
        stats = {c: mean_std(cells[(ds, c)]) for c in ours}
        best_ours = best_per_row({c: (None if m is None else round(m, 1)) for c, (m, _) in stats.items()})
        row_pub = pub["scores"].get(ds, {})
        best_pub = best_per_row({c: row_pub.get(c) for c in theirs})
        cell = []
        for c in ours:
            done = cells[(ds, c)]
            text = "—" if not done else f"{mean_pm_std(done, '{:.1f}')} ({len(done)}/{len(spec.seeds)})"
            cell.append((f"**{text}**" if c in best_ours else text) + (" †" if (ds, c) in mixed else ""))
        for c in theirs:
            v = row_pub.get(c)
            text = "—" if v is None else f"{v:.1f}"
            cell.append(f"**{text}**" if c in best_pub else text)
        lines.append(f"| {ds} | " + " | ".join(cell) + " |")
    if mixed:
        lines.append("\n† its seeds trained on the arrays of more than one kind of processor: one recipe, slightly "
                     "different data (README, \"One recipe, other processors\")")
    return "\n".join(lines) + "\n"


def env_markdown(spec: GridSpec, results_root: str | Path = RESULTS_ROOT) -> str:
    """The Table 6 / 7 analogue for every column of a grid: one row per env, each cell
    :func:`env_averages` (the mean over the env's datasets of the seed-mean score; "—" while a dataset has
    no finished trial), the best of each row in bold; a last row "all" averages the env rows (none while
    one is missing). A mean that stands on fewer seeds than the grid plans on some dataset says so, as
    "(fewest/planned)", like the Table 3 cells: "28.2 (1/3)" when one of the env's datasets has 1 seed of 3."""
    names = columns(spec)
    planned = len(spec.seeds)
    avgs = {c: env_averages(spec, c, results_root) for c in names}
    envs = list(avgs[names[0]])
    rows = [(env, {c: (avgs[c][env]["mean"], avgs[c][env]["seeds"]) for c in names}) for env in envs]
    rows.append(("all", {c: (None if any(avgs[c][e]["mean"] is None for e in envs)
                             else float(np.mean([avgs[c][e]["mean"] for e in envs])),
                             min(avgs[c][e]["seeds"] for e in envs)) for c in names}))
    lines = ["| env | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for env, row in rows:
        best = best_per_row({c: (None if v is None else round(v, 1)) for c, (v, _) in row.items()})
        text = ["—" if v is None else f"{v:.1f}" + (f" ({n}/{planned})" if n < planned else "")
                for v, n in row.values()]
        lines.append(f"| {env} | " + " | ".join(f"**{t}**" if c in best else t for c, t in zip(row, text)) + " |")
    return "\n".join(lines) + "\n"


def data_kinds(results: dict[str, dict]) -> dict[tuple[str, str], set[str]]:
    """{(dataset, column): the kinds of data its finished seeds trained on}: the ``dataset_arrays`` hash where
    a result records it, else the CPU it ran on (older results; "CPU not recorded" for the oldest). One recipe gives other arrays on another kind of processor, so two kinds in a cell mean
    its mean +- std mixes slightly different datasets."""
    kinds: dict[tuple[str, str], set[str]] = {}
    for r in results.values():
        t = Trial(**r["trial"])
        kinds.setdefault((t.dataset, t.column), set()).add(
            r.get("dataset_arrays") or f"CPU {r.get('cpu', 'not recorded')}")
    return kinds


def success_markdown(spec: GridSpec, results_root: str | Path = RESULTS_ROOT) -> str:
    """The maze grid's table: per dataset and algo, the success rate and the normalised score of the last
    point of each curve, mean ± std (population) over the finished seeds (done/planned), the value alone
    for a single seed; rows without a finished trial are left out. A trial that recorded no success rate
    (none before the maze tests reported it) says so."""
    res = load_results(spec, results_root)
    lines = ["| dataset | algo | seeds | success rate | normalised score |", "|---|---|---|---|---|"]
    for ds in spec.datasets:
        for algo in spec.algos:
            rs = [r for r in res.values() if r["trial"]["dataset"] == ds and r["trial"]["algo"] == algo]
            if not rs:
                continue
            succ = [100 * r["score"]["success_rate"] for r in rs if "success_rate" in r["score"]]
            s_txt = "not recorded" if not succ else mean_pm_std(succ, "{:.0f}") + " %"
            score = mean_pm_std([r["score"]["normalized_mean"] for r in rs], "{:.1f}")
            lines.append(f"| {ds} | {algo} | {len(rs)}/{len(spec.seeds)} | {s_txt} | {score} |")
    if len(lines) == 2:
        lines.append("| (no trial finished yet) | | | | |")
    return "\n".join(lines) + "\n"


def probe_markdown(store: dict) -> str:
    """The test-time-ask probe (``scripts/ae_conditioning.py``, stored in :data:`PROBE_FILE`) as a table.

    One row per probed trial and set of reset seeds (``eval_seed``+): the score with c(s) as the trial was
    trained, with the best of its constant asks (and which label quantile that was), and with c(s) refitted
    at each other sigma2; with the success rate too where the evaluation recorded one. Bold: the best score
    of the row as shown (one decimal; none where every ask ties). A line under the table gives the sigma2 the
    trials were trained with (``sigma2_as_trained``). Then the fair comparison, where the store names a sigma2
    in advance (``named_in_advance``: the value, the trials it was chosen on, when): its refit against c(s) as
    trained, per env (an env's scores share a scale: PointMaze's is a return, AntMaze's a success rate), only
    on trials it was not chosen on; runs where every ask ties (a policy that never reaches the goal) or that
    lack the refit are named instead of counted."""
    runs = store.get("runs") or []
    if not runs:
        raise ValueError("probe_markdown needs a probe store with at least one run (scripts/ae_conditioning.py "
                         f"writes one to {PROBE_FILE}); got {sorted(store)!r}")
    named = store.get("named_in_advance") or {}
    after = set(named.get("named_after", [])) if "sigma2" in named else set()

    def key(r: dict) -> str:
        return f"{r['grid']}/{r['run']}"

    def parts(r: dict) -> tuple[dict, list[dict], dict[float, dict]]:
        own = [x for x in r["results"] if x["asked"] == "c(s)"]
        const = [x for x in r["results"] if x["constant"]]
        if not own or not const:
            raise ValueError(f"probe run {key(r)} (reset seeds {r['eval_seed']}+) lacks its c(s) row or its "
                             "constant asks; every run of scripts/ae_conditioning.py has both")
        return own[0], const, {float(x["asked"].split("=")[1]): x for x in r["results"]
                               if x["asked"].startswith("c(s) sigma2=")}

    def shown(x: dict) -> str:
        return f"{x['normalized_mean']:.1f}" + (f", {100 * x['success_rate']:.0f} %" if "success_rate" in x else "")

    parsed = {id(r): parts(r) for r in runs}  # (c(s) row, constant asks, refits by sigma2) per run
    sigma2s = sorted({s2 for own, const, ref in parsed.values() for s2 in ref})
    lines = ["| trial | reset seeds | c(s) as trained | best constant ask | "
             + " | ".join(f"c(s) sigma2 {s2:g}" for s2 in sigma2s) + " |", "|---" * (4 + len(sigma2s)) + "|"]
    for r in runs:
        own, const, ref = parsed[id(r)]
        top = max(const, key=lambda x: x["normalized_mean"])
        cells = [own, top, *ref.values()]
        vals = [round(x["normalized_mean"], 1) for x in cells]
        best = max(vals) if max(vals) > min(vals) else None  # a row of ties has no best

        def cell(x: dict) -> str:
            return f"**{shown(x)}**" if round(x["normalized_mean"], 1) == best else shown(x)

        q = 100 * float(top["asked"].removeprefix("label q"))
        chosen = f" (sigma2 {named['sigma2']:g} chosen on it)" if key(r) in after else ""
        lines.append(f"| {key(r)}{chosen} | {r['eval_seed']}+ | {cell(own)} | {cell(top)} ({q:g} % label) | "
                     + " | ".join(cell(ref[s2]) if s2 in ref else "—" for s2 in sigma2s) + " |")
    trained = sorted({r["sigma2_as_trained"] for r in runs if "sigma2_as_trained" in r})
    lines.append("\nc(s) as trained: sigma2 = " + (" or ".join(f"{x:g}" for x in trained) or "not recorded")
                 + (" in every run" if all("sigma2_as_trained" in r for r in runs) else " where recorded") + ".")
    if "sigma2" not in named:
        return "\n".join(lines) + "\n"
    s2 = float(named["sigma2"])
    held = [r for r in runs if key(r) not in after]
    lines.append(f"\nsigma2 = {s2:g}, named in advance ({named.get('when', 'when: not recorded')}) after "
                 f"{len(after)} trial{'s' * (len(after) != 1)}, against c(s) as trained on the trials it was not "
                 "chosen on, per env:")
    for env in dict.fromkeys(parse_name(r["dataset"])[0] for r in held):
        rs = [r for r in held if parse_name(r["dataset"])[0] == env]
        no_refit = [r for r in rs if s2 not in parsed[id(r)][2]]
        ties = [r for r in rs if r not in no_refit and len({round(x["normalized_mean"], 1) for x in r["results"]}) == 1]
        use = [r for r in rs if r not in no_refit and r not in ties]
        txt = f"- {env}: "
        if use:
            d = [parsed[id(r)][2][s2]["normalized_mean"] - parsed[id(r)][0]["normalized_mean"] for r in use]
            n, k = len(use), len({key(r) for r in use})
            txt += (f"{n} probe{'s' * (n != 1)} of {k} trial{'s' * (k != 1)}, higher on {sum(x > 0 for x in d)}, "
                    f"lower on {sum(x < 0 for x in d)}, level on {sum(x == 0 for x in d)}; {np.mean(d):+.1f} points "
                    f"on average (from {min(d):+.1f} to {max(d):+.1f})")
        else:
            txt += "no probe to count"
        for what, rr in (("every ask scores the same", ties), (f"no sigma2 {s2:g} refit", no_refit)):
            if rr:
                txt += f"; not counted ({what}): " + ", ".join(f"{key(r)} ({r['eval_seed']}+)" for r in rr)
        lines.append(txt)
    if not held:
        lines.append("- no probe yet of a trial it was not chosen on")
    return "\n".join(lines) + "\n"


def plain(x: float, digits: int) -> str:
    """``x`` to ``digits`` decimals, a value that rounds to zero without its minus sign ("0.0", not "-0.0")."""
    text = f"{x:.{digits}f}"
    return text[1:] if text.startswith("-") and text.lstrip("-0.") == "" else text


def diagnosis_markdown(store: dict) -> str:
    """A one-change-at-a-time store (``scripts/iql_diagnosis.py``, :data:`IQL_DIAGNOSIS_FILE`) as a table:
    one row per variant and seed, in the store's order: what it changes, the learning curve (the score at
    each evaluation, to 1), its peak and its last point (to 0.1), where the final network's advantage
    weights fall (the expert half's share of their sum, the top 1 %'s share, the fraction at the clip; "—"
    where not recorded), and for the recipe's runs whether they reproduced the stored grid trial."""
    runs = store.get("runs") or []
    if not runs:
        raise ValueError("diagnosis_markdown needs a store with at least one run (scripts/iql_diagnosis.py "
                         f"writes one to {IQL_DIAGNOSIS_FILE}); got {sorted(store)!r}")

    def change(c: dict) -> str:
        return ", ".join(f"{sec}.{k} = {v}" for sec, kv in c.items() for k, v in kv.items()) or "none (the grids' recipe)"

    def curve(points: list) -> str:
        return " ".join(plain(p["normalized_mean"], 0) for p in points)

    def same(r: dict) -> str:
        return {True: "yes", False: "no"}.get(r.get("same_as_table3"), "—")

    def weights(r: dict) -> str:
        w = r.get("weights")
        return (f"{w['expert_share']:.0%} | {w['top_1pct_share']:.0%} | {w['at_clip']:.1%}" if w else "— | — | —")
    lines = ["| variant | change | seed | score at each evaluation | peak | last | final weights: expert half's "
             "share | top 1 %'s share | at the clip | same as the grid's trial |", "|---" * 10 + "|"]
    lines += [f"| {r['variant']} | {change(r['changes'])} | {r['seed']} | "
              f"{curve(r['curve'])} | {plain(r['peak'], 1)} | {plain(r['last'], 1)} | {weights(r)} | "
              f"{same(r)} |" for r in runs]
    return "\n".join(lines)


def posture_markdown(store: dict) -> str:
    """Where trained agents' bodies go (``scripts/rollout_posture.py``, stored in :data:`POSTURE_FILE`) as a
    table: per dataset a row for its own episodes (and one per part of a mixed dataset, where stored), then
    one per trial and set of reset seeds: the score, the distance travelled (mean, and the least and most of
    one episode), how many episodes stood still and how many went on their back, the pitch (the mean over
    episodes, and the least and most of one episode's mean), the opening lean (likewise; "—" in an entry
    written before it was recorded) and the root's z."""
    runs = store.get("runs") or []
    if not runs:
        raise ValueError("posture_markdown needs a posture store with at least one run (scripts/rollout_posture.py "
                         f"writes one to {POSTURE_FILE}); got {sorted(store)!r}")

    def row(name: str, seeds: str, score: str, p: dict) -> str:
        lean = (f"{p['opening_lean_mean']:.3f} ({p['opening_lean_min']:.3f} - {p['opening_lean_max']:.3f})"
                if "opening_lean_mean" in p else "—")
        return (f"| {name} | {seeds} | {score} | {plain(p['distance_mean'], 1)} ({plain(p['distance_min'], 1)} - "
                f"{plain(p['distance_max'], 1)}) | {p['still']} of {p['episodes']} | {p['on_back']} | {p['pitch_mean']:.2f} "
                f"({p['pitch_min']:.2f} - {p['pitch_max']:.2f}) | {lean} | {p['rootz_mean']:.3f} |")
    lines = ["| trial or data | reset seeds | score | distance (m): mean (min - max) | stood still | on its back | "
             "pitch (rad): mean (min - max) | opening lean (rad): mean (min - max) | root z |", "|---" * 9 + "|"]
    for name in sorted({r["dataset"] for r in runs}):
        lines.append(row(f"{name}: the data's own episodes", "—", "—", store["data"][name]))
        lines += [row(f"{name}: the data's {part} part", "—", "—", p)
                  for part, p in store["data"][name].get("parts", {}).items()]
        lines += [row(f"{r['grid']}/{r['run']}", f"{r['eval_seed']}+", f"{r['normalized_mean']:.1f}", r)
                  for r in runs if r["dataset"] == name]
    return "\n".join(lines)
