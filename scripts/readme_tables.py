"""Print the README's tables (datasets, behaviour policies, shipped checkpoints, the experiments, the
test-time-ask probe, the rollouts' posture, the IQL diagnosis, the mazes) from the committed cards and the results store.

    python scripts/readme_tables.py
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for _p in (str(ROOT), str(ROOT / "scripts")):  # run as a script from anywhere: this repository's code
    if _p not in sys.path:
        sys.path.insert(0, _p)
from cgm_lite.experiments import results as R  # noqa: E402
from dataset_arrays import CARDS, OUT as ARRAYS_FILE, comparison_markdown  # noqa: E402

# D4RL's sizes (Fu et al. 2020: 1M steps per level, medium-expert = both). We do not have the return
# statistics or the medium-replay sizes of its files, so the table does not quote them.
D4RL_SIZE = {"random": "1M", "medium": "1M", "expert": "1M", "medium-expert": "2M",
             "medium-replay": "the replay buffer up to medium"}


def dataset_table() -> str:
    """The dataset table from data/datasets.json (written by scripts/dataset_cards.py)."""
    cards = json.loads((ROOT / "data" / "datasets.json").read_text())
    rows = ["| dataset | transitions | episodes | normalised return of its episodes | D4RL's size |",
            "|---|---|---|---|---|"]
    for name, c in cards.items():
        if "normalized_mean" not in c:  # a maze: maze_dataset_table
            continue
        level = name.split("-", 1)[1]
        rows.append(f"| {name} | {c['transitions']:,} | {c['episodes']:,} | {c['normalized_mean']:.1f} +- "
                    f"{c['normalized_std']:.1f} | {D4RL_SIZE[level]} |")
    return "\n".join(rows)


def dataset_arrays_table() -> str:
    """The same recipes on other kinds of processor (scripts/dataset_arrays.py's store) beside the cards."""
    return comparison_markdown(json.loads(ARRAYS_FILE.read_text()), json.loads(CARDS.read_text()))


def maze_dataset_table() -> str:
    """The maze datasets' table from data/datasets.json: how often the data's episodes reach the test goal."""
    cards = json.loads((ROOT / "data" / "datasets.json").read_text())
    rows = ["| dataset | transitions | episodes | episodes with reward (at the test goal) | test start -> goal "
            "(cell) | the controller |", "|---|---|---|---|---|---|"]
    for name, c in cards.items():
        if "share_with_reward" not in c:
            continue
        if "flips" in c:
            what = ("every episode sent from the test start to the test goal" if c["goals"] == "fixed" else
                    f"{c['goals']} goals, {c['goals_reached']:,} reached")
            ctrl = f"ant: {what}; {c['flips']} episodes ended by a fall"
        else:
            ctrl = f"point: {c['controller_goals_reached']:,} random goals reached"
        rows.append(f"| {name} | {c['transitions']:,} | {c['episodes']:,} | {c['episodes_with_reward']:,} "
                    f"({100 * c['share_with_reward']:.0f} %) | {tuple(c['test_start_cell'])} -> "
                    f"{tuple(c['test_goal_cell'])} | {ctrl} |")
    return "\n".join(rows)


def policy_table() -> str:
    """The locomotion behaviour policies' levels from data/policies/<env>/levels.json. The goal-reaching ant
    (data/policies/ant-goal) has no levels: README describes it in its own section."""
    rows = ["| env | level | snapshot (SAC env steps) | return (10 stochastic episodes) | normalised | aim |",
            "|---|---|---|---|---|---|"]
    for folder in sorted((ROOT / "data" / "policies").iterdir()):
        lv = folder / "levels.json"
        if folder.name == "ant-goal":
            continue
        if not lv.exists():
            rows.append(f"| {folder.name} | — | training in progress (no level chosen yet) | | | |")
            continue
        t = json.loads(lv.read_text())
        for level in ("random", "medium", "expert"):
            c = t["cards"][level]
            aim = {"random": "—",
                   "medium": f"band {t['medium_band'][0]}-{t['medium_band'][1]}: "
                             f"{'inside' if t['medium_in_band'] else 'NOT reached'}",
                   "expert": f">= {t['expert_aim']}: {'reached' if t['expert_reaches_aim'] else 'NOT reached'}"}
            rows.append(f"| {folder.name} | {level} | {c['env_steps']:,} | {c['return_mean']:.0f} +- "
                        f"{c['return_std']:.0f} | {c['normalized_score']:.1f} | {aim[level]} |")
    return "\n".join(rows)


def checkpoint_table() -> str:
    rows = ["| algo | updates | normalised score, last iteration (10 episodes) | episode length | learning curve: "
            "min - max over its points (best at) | training CPU time |",
            "|---|---|---|---|---|---|"]
    for ds in sorted((ROOT / "data" / "checkpoints").iterdir()):
        for p in sorted(ds.glob("*/card.json")):  # one folder per shipped algo
            algo = p.parent.name
            c = json.loads(p.read_text())
            e, curve = c["evaluation"], c.get("learning_curve", [])
            span = "—"
            if curve:
                lo, hi = min(q["normalized_mean"] for q in curve), max(curve, key=lambda q: q["normalized_mean"])
                span = f"{lo:.1f} - {hi['normalized_mean']:.1f} ({hi['step']:,})"
            cpu = c.get("training_cpu_seconds")
            rows.append(f"| {algo} ({ds.name}) | {c['updates']:,} | {e['normalized_mean']:.1f} +- "
                        f"{e['normalized_std']:.1f} | {e['length_mean']:.0f} | {span} | "
                        f"{'—' if cpu is None else f'{cpu / 60:.1f} min'} |")
    return "\n".join(rows)


def experiment_tables() -> str:
    """Table 3 beside the published numbers (its cgm-noae column is ablation I), for the fp32 grid and the
    earlier bf16 one, the per-env averages (Tables 6 / 7) of the fp32 grid and of ablation II (whose
    variants are also shown per dataset, beside its full model), and the compute the grids took."""
    out = []
    for name in ("table3", "table3_bf16", "ablation2"):
        spec = R.load_spec(ROOT / "experiments" / f"{name}.toml")
        res = R.load_results(spec)
        cpu = sum(r["times"]["train_cpu_seconds"] for r in res.values()) / 3600
        out.append(f"{name}: {len(res)} trial{'' if len(res) == 1 else 's'} finished, {cpu:.1f} CPU-hours of training")
        if name.startswith("table3") and res:
            out.append(R.table3_markdown(spec))
        if name == "ablation2" and res:
            out.append(f"{name} per dataset, the last point (done/planned seeds; cgm: the full model; bold: the best "
                       "of the row)")
            out.append(R.table3_markdown(spec, published_path=None))
        if name != "table3_bf16" and res:
            out.append(f"{name} per env, the mean over its three datasets of each dataset's mean over seeds "
                       f"(the paper's Table {6 if name == 'table3' else 7}; — while a dataset has none; "
                       "(n/planned): n, the fewest seeds finished on one of its datasets, where that is fewer "
                       "than planned; bold: the best of the row)")
            out.append(R.env_markdown(spec))
    return "\n\n".join(out)


def rerun_table() -> str:
    """ablation2's full model beside table3's same trial (same recipe, seed and settings): a trial on
    another kind of processor's arrays where table3's ran elsewhere, a plain repeat where the arrays agree.
    "the same curve": whether every evaluation of the two learning curves gave the same score, else the
    first step where they part."""
    table3, ablation2 = (R.load_spec(ROOT / "experiments" / f"{n}.toml") for n in ("table3", "ablation2"))
    found = {g.name: R.load_results(g) for g in (table3, ablation2)}
    cpu = {name: {k: r.get("cpu", "CPU not recorded").split(",")[0] for k, r in res.items()} for name, res in found.items()}
    same = {True: "yes", False: "no", None: "not recorded for table3's"}
    rows = ["| trial | table3 (CPU) | ablation2 (CPU) | the same arrays | the same curve | ablation2 - table3 |",
            "|---|---|---|---|---|---|"]
    for p in R.paired_scores(table3, ablation2):
        a, b = (found[g.name][p["id"]]["curve"] for g in (table3, ablation2))
        parted = [x["step"] for x, y in zip(a, b) if x["normalized_mean"] != y["normalized_mean"]]
        curve = (f"yes, all {len(a)} points" if not parted and len(a) == len(b)
                 else f"no, from {parted[0]:,} updates" if parted else "no: other lengths")
        rows.append(f"| {p['id']} | {p['a']:.1f} ({cpu['table3'][p['id']]}) | {p['b']:.1f} "
                    f"({cpu['ablation2'][p['id']]}) | {same[p['same_data']]} | {curve} | {p['b'] - p['a']:+.1f} |")
    return "\n".join(rows)


def probe_table() -> str:
    """What CGM is asked at test time: scripts/ae_conditioning.py's store, one row per probed trial."""
    return R.probe_markdown(json.loads(R.PROBE_FILE.read_text()))


def posture_table() -> str:
    """Where the bodies of trained agents go (scripts/rollout_posture.py's store), beside the data's episodes."""
    return R.posture_markdown(json.loads(R.POSTURE_FILE.read_text()))


def iql_diagnosis_table() -> str:
    """IQL on halfcheetah-medium-expert, the recipe against one change at a time (scripts/iql_diagnosis.py)."""
    return R.diagnosis_markdown(json.loads(R.IQL_DIAGNOSIS_FILE.read_text()))


def maze_tables(specs=("mazes", "mazes_sigma")) -> str:
    """The maze grids' success rates and scores (notebook 09 shows the same tables), and their compute."""
    out = []
    for name in specs:
        spec = R.load_spec(ROOT / "experiments" / f"{name}.toml")
        res = R.load_results(spec)
        cpu = sum(r["times"]["train_cpu_seconds"] for r in res.values()) / 3600
        out.append(f"{name}: {len(res)} trials finished, {cpu:.1f} CPU-hours of training\n\n" + R.success_markdown(spec))
    return "\n".join(out)


if __name__ == "__main__":
    print(dataset_table(), dataset_arrays_table(), maze_dataset_table(), policy_table(), checkpoint_table(), experiment_tables(), rerun_table(), probe_table(), posture_table(), iql_diagnosis_table(), maze_tables(), sep="\n\n")
    sys.exit(0)
