"""The command line: one command's module and arguments at a time, flags built from the config dataclasses
(help = the field's comment), aliases, changes, the training command's recipe and learning curve."""
import dataclasses
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import cgm_lite.cli
import cgm_lite.cli.agents
from cgm_lite import config as C
from cgm_lite.cli.flags import config_changes, field_comments
from cgm_lite.config import (QUICK_STEPS, CQLConfig, GAEConfig, IQLConfig, MDIConfig, MLPConfig, PredictorConfig, TrainConfig,
                             ValueConfig, preset)
from cgm_lite.experiments.train import TrainResult

CONFIG_SOURCE = Path(C.__file__).read_text()
CLASSES = (ValueConfig, GAEConfig, PredictorConfig, MDIConfig, MLPConfig, IQLConfig, CQLConfig, TrainConfig)
SIZED = {"model": ("obs_dim", "act_dim", "conditioning", "cond_scale")}  # set by the data and --algo


def comments_in_source(cls) -> dict[str, str]:
    """The trailing comment of each field line of ``cls`` in config.py, read with a regular expression."""
    body = CONFIG_SOURCE.split(f"class {cls.__name__}:", 1)[1].split("def __post_init__", 1)[0]
    out = {}
    for line in body.splitlines():
        m = re.match(r"^    (\w+): [^#]*#\s*(.*?)\s*$", line)
        if m:
            out[m.group(1)] = m.group(2)
    return out


def parse(*flags, algo="cgm"):
    argv = ["train", "--dataset", "hopper-medium-replay", "--algo", algo, *flags]
    return cgm_lite.cli.build_parser(argv).parse_args(argv)


def test_field_comments_are_the_comments_in_config_py():
    assert field_comments(ValueConfig)["sigma"] == ("sigma1 of the expectile loss: 0.5 fits the mean, "
                                                    "-> 1 the maximum")
    assert field_comments(GAEConfig)["lam"].startswith("GAE lambda: 0 = one-step TD error")
    for cls in CLASSES:
        want = comments_in_source(cls)
        assert set(want) == {f.name for f in dataclasses.fields(cls)}, cls.__name__  # every field commented
        assert field_comments(cls) == want, cls.__name__


def test_train_help_lists_the_flags_with_their_comments():
    env = dict(os.environ, COLUMNS="200")
    p = subprocess.run([sys.executable, "-m", "cgm_lite", "train", "--help"], capture_output=True, text=True,
                       timeout=120, env=env)
    assert p.returncode == 0, p.stderr
    text = " ".join(p.stdout.split())  # argparse wraps long help lines
    assert f"--value.sigma SIGMA {field_comments(ValueConfig)['sigma']}" in text
    assert f"--train.steps STEPS, --steps STEPS {field_comments(TrainConfig)['steps']}" in text
    assert f"--gae.lam LAM, --lam LAM {field_comments(GAEConfig)['lam']}" in text
    assert "--train.bf16, --no-train.bf16, --bf16, --no-bf16" in text
    assert f"--iql.expectile EXPECTILE {field_comments(IQLConfig)['expectile']}" in text
    assert f"--cql.policy_lr_scale POLICY_LR_SCALE {field_comments(CQLConfig)['policy_lr_scale']}" in text
    assert "--eval-every EVAL_EVERY evaluate every N updates" in text
    for algo in ("cgm", "cgm-noae", "dt", "act", "bc", "rvs", "iql", "cql"):
        assert algo in text
    # the sizes the data and --algo set are not flags
    for name in ("obs_dim", "act_dim", "conditioning", "cond_scale"):
        assert f"--model.{name}" not in text


def test_every_flag_carries_its_fields_help(monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", "200")
    with pytest.raises(SystemExit) as e:
        cgm_lite.cli.build_parser(["train", "--help"]).parse_args(["train", "--help"])
    assert e.value.code == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert len(C.STAGES) == len(CLASSES) == 8
    for section, cls in zip(C.STAGES, CLASSES):
        for name, comment in field_comments(cls).items():
            if name in SIZED.get(section, ()) or (section == "mlp" and name in ("obs_dim", "act_dim")):
                continue
            assert f"--{section}.{name}" in help_text and " ".join(comment.split()) in help_text, name


def test_the_mlp_sizes_are_not_flags():
    with pytest.raises(SystemExit):
        parse("--mlp.obs_dim", "3")
    with pytest.raises(SystemExit):
        parse("--mlp.act_dim", "3")


def test_new_sections_and_none_values_reach_the_config():
    args = parse("--train.grad_clip", "none", "--iql.expectile", "0.9", "--cql.n_actions", "4",
                 "--mlp.hidden", "32", "--iql.reward_scale", "act", "--cql.reward_scale", "2", algo="iql")
    changes = config_changes(args)
    assert changes == {"train": {"grad_clip": None}, "iql": {"expectile": 0.9, "reward_scale": "act"},
                       "cql": {"n_actions": 4, "reward_scale": 2.0}, "mlp": {"hidden": 32}}
    cfg = preset("lesson", "iql").override(changes)
    assert cfg.train.grad_clip is None and cfg.iql.expectile == 0.9 and cfg.cql.n_actions == 4
    assert config_changes(parse("--train.grad_clip", "0.5"))["train"] == {"grad_clip": 0.5}
    assert parse("--eval-every", "7").eval_every == 7 and parse().eval_every == 0


def test_aliases_and_config_changes():
    args = parse("--steps", "7", "--lam", "0.3", "--value.sigma", "0.7", "--no-bf16")
    assert config_changes(args) == {"train": {"steps": 7, "bf16": False}, "gae": {"lam": 0.3},
                                    "value": {"sigma": 0.7}}
    assert config_changes(parse()) == {}  # nothing given: every setting stays the preset's
    assert config_changes(parse("--train.steps", "9", "--bf16")) == {"train": {"steps": 9, "bf16": True}}
    # --fp32 turns off the sequence models' bf16 recipe
    assert config_changes(parse("--fp32")) == {"train": {"bf16": False}}
    assert preset("lesson", "cgm").override(config_changes(parse("--fp32"))).train.bf16 is False


def test_flag_types_reach_a_valid_config():
    args = parse("--value.reward_scale", "act", "--predictor.sigma2", "0.9", "--model.ablation", "none",
                 "--train.betas", "0.8", "0.95", "--no-model.fast", "--gae.normalize", "none")
    changes = config_changes(args)
    # "none" is the value None, given (a flag not given is absent, not None)
    assert changes["value"] == {"reward_scale": "act"} and changes["model"] == {"ablation": None, "fast": False}
    assert changes["train"] == {"betas": (0.8, 0.95)}
    cfg = preset("lesson").override(changes)
    assert cfg.train.betas == (0.8, 0.95) and cfg.model.fast is False and cfg.gae.normalize == "none"
    assert cfg.model.ablation is None and cfg.predictor.sigma2 == 0.9
    assert config_changes(parse("--value.reward_scale", "2"))["value"] == {"reward_scale": 2.0}
    assert config_changes(parse("--model.ablation", "c"))["model"] == {"ablation": "c"}
    # an ablation preset turned back to the full model from the command line
    ab = preset("lesson").override({"model": {"ablation": "c"}})
    assert ab.override(config_changes(parse("--model.ablation", "none"))).model.ablation is None


def test_bad_flag_values_are_usage_errors(capsys):
    for flags in (["--train.steps", "many"], ["--model.obs_dim", "3"]):
        with pytest.raises(SystemExit) as e:
            parse(*flags)
        assert e.value.code == 2
    assert "error:" in capsys.readouterr().err


def test_a_value_the_config_refuses_exits_2_before_loading_data(monkeypatch, capsys):
    def no_data(*a, **k):
        raise AssertionError("the dataset must not be loaded before the config is validated")
    monkeypatch.setattr(cgm_lite.cli.agents, "load_dataset", no_data)
    assert cgm_lite.cli.main(["train", "--dataset", "hopper-medium-replay", "--algo", "bc",
                              "--eval-every", "-1", "--out", "unused"]) == 2
    assert "--eval-every must be >= 0" in capsys.readouterr().err
    code = cgm_lite.cli.main(["train", "--dataset", "hopper-medium-replay", "--algo", "bc",
                              "--value.sigma", "1.5", "--out", "unused"])
    err = capsys.readouterr().err
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert lines == ["error: sigma must be a number in (0.0, 1.0) (0.5 = mean, -> 1 = maximum), got 1.5"]
    assert "Traceback" not in err
    assert cgm_lite.cli.main(["train", "--dataset", "hopper-medium-replay", "--algo", "bc",
                              "--steps", "0"]) == 2
    assert "steps must be a positive integer, got 0" in capsys.readouterr().err


# ----------------------------------------------------------------------------- one command at a time

def test_commands_and_their_modules():
    assert list(cgm_lite.cli.COMMANDS) == ["doctor", "datasets", "train", "evaluate", "pipeline", "grid", "results"]
    for name in cgm_lite.cli.COMMANDS:
        module = cgm_lite.cli.command_module(name)
        assert callable(module.add_arguments), name
    assert cgm_lite.cli.command_module("doctor").__name__ == "cgm_lite.cli.doctor"
    assert cgm_lite.cli.command_module("datasets").__name__ == "cgm_lite.cli.datasets"
    for name in ("train", "evaluate", "pipeline"):
        assert cgm_lite.cli.command_module(name) is cgm_lite.cli.agents
    assert cgm_lite.cli.command_module("grid") is cgm_lite.cli.command_module("results")
    assert cgm_lite.cli.command_module("grid").__name__ == "cgm_lite.cli.grid"


@pytest.mark.parametrize("command, argv, attrs", [
    ("doctor", ["--no-render"], {"no_render": True}),
    ("datasets", ["list"], {"action": "list"}),
    ("train", ["--dataset", "d", "--algo", "rvs", "--eval-every", "4"], {"algo": "rvs", "eval_every": 4}),
    ("evaluate", ["--checkpoint", "c.pt", "--sequential"], {"sequential": True, "episodes": 10}),
    ("pipeline", ["--dataset", "d"], {"algo": "cgm", "episodes": 10}),
])
def test_add_arguments_builds_a_commands_parser(command, argv, attrs):
    import argparse
    p = argparse.ArgumentParser()
    cgm_lite.cli.command_module(command).add_arguments(command, p)
    args = p.parse_args(argv)
    assert callable(args.func) and all(getattr(args, k) == v for k, v in attrs.items())


def test_build_parser_builds_only_the_chosen_commands_arguments(capsys):
    argv = ["train", "--dataset", "x", "--algo", "bc", "--steps", "3"]
    assert cgm_lite.cli.build_parser(argv).parse_args(argv).__dict__["train.steps"] == 3
    # a parser built for another command does not know train's flags
    with pytest.raises(SystemExit) as e:
        cgm_lite.cli.build_parser(["doctor"]).parse_args(argv)
    assert e.value.code == 2 and "unrecognized arguments" in capsys.readouterr().err
    # every command is listed even when none is chosen
    with pytest.raises(SystemExit) as e:
        cgm_lite.cli.build_parser(["--help"]).parse_args(["--help"])
    out = capsys.readouterr().out
    assert e.value.code == 0 and all(name in out for name in cgm_lite.cli.COMMANDS)
    ev = cgm_lite.cli.build_parser(["evaluate", "--checkpoint", "c.pt"]).parse_args(["evaluate", "--checkpoint",
                                                                                     "c.pt"])
    assert (ev.episodes, ev.seed, ev.sequential) == (10, 100, False)
    pl = cgm_lite.cli.build_parser(["pipeline", "--dataset", "d"]).parse_args(["pipeline", "--dataset", "d"])
    assert pl.algo == "cgm" and pl.episodes == 10 and pl.eval_every == 2500  # the pipeline draws its curve
    no_algo = ["train", "--dataset", "d"]
    with pytest.raises(SystemExit):  # train has no default algorithm
        cgm_lite.cli.build_parser(no_algo).parse_args(no_algo)


PROBE = """
import contextlib, io, json, runpy, sys
out = []
for argv in json.loads(sys.argv[1]):
    sys.argv = ["cgm_lite", *argv]
    code = None
    with contextlib.redirect_stdout(io.StringIO()) as buf:
        try:
            runpy.run_module("cgm_lite", run_name="__main__", alter_sys=True)
        except SystemExit as e:
            code = e.code
    out.append({"argv": argv, "code": code, "torch": "torch" in sys.modules, "stdout": buf.getvalue()})
print(json.dumps(out))
"""


def test_help_and_light_commands_do_not_import_torch():
    """``python -m cgm_lite --help`` (and doctor's help, datasets list) in a fresh interpreter: torch never
    imported. train --help, last, does import it, which shows the probe sees an import when there is one."""
    runs = [["--help"], ["doctor", "--help"], ["datasets", "--help"], ["datasets", "list"], ["train", "--help"]]
    p = subprocess.run([sys.executable, "-c", PROBE, json.dumps(runs)], capture_output=True, text=True,
                       timeout=120, env=dict(os.environ, COLUMNS="200"))
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout.splitlines()[-1])
    assert [r["code"] for r in res] == [0, 0, 0, 0, 0]
    assert [r["torch"] for r in res] == [False, False, False, False, True]
    assert all(name in res[0]["stdout"] for name in cgm_lite.cli.COMMANDS)
    assert "hopper-medium-replay" in res[3]["stdout"] and "--train.steps" in res[4]["stdout"]


def test_train_command_uses_the_algorithms_recipe_and_prints_the_curve(monkeypatch, capsys, tmp_path):
    seen = {}

    def fake_train_agent(ds, algo, cfg, seed, out_dir, eval_every, eval_episodes):
        seen.update(algo=algo, cfg=cfg, seed=seed, out_dir=out_dir, eval_every=eval_every, ds=ds,
                    eval_episodes=eval_episodes)
        curve = [{"step": 5, "normalized_mean": 12.34, "normalized_std": 1.5, "cpu_seconds": 30.0},
                 {"step": 10, "normalized_mean": 20.0, "normalized_std": 2.0, "cpu_seconds": 60.0}]
        return TrainResult(10, [0.1] * 10, 1.0, tmp_path / "checkpoint.pt", curve)

    monkeypatch.setattr(cgm_lite.cli.agents, "train_agent", fake_train_agent)
    monkeypatch.setattr(cgm_lite.cli.agents, "load_dataset", lambda name, size, seed: f"data:{name}:{size}")
    code = cgm_lite.cli.main(["train", "--dataset", "hopper-medium-replay", "--algo", "iql", "--steps", "10",
                              "--train.batch_size", "32", "--eval-every", "5", "--seed", "3", "--out",
                              str(tmp_path)])
    assert code == 0
    cfg = seen["cfg"]
    # the lesson preset with IQL's recipe, then the user's flags
    assert cfg.train.lr == 3e-4 and cfg.train.grad_clip is None and cfg.train.warmup_steps == 0
    assert cfg.train.batch_size == 32 and cfg.train.steps == 10
    assert (seen["algo"], seen["seed"], seen["eval_every"], seen["eval_episodes"]) == ("iql", 3, 5, 10)
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.strip().startswith("update")]
    assert lines == ["  update       5: normalised   12.3 +-   1.5  (0.5 CPU-min)",
                     "  update      10: normalised   20.0 +-   2.0  (1.0 CPU-min)"]
    assert f"trained iql for 10 updates; checkpoint {tmp_path / 'checkpoint.pt'}" in out
    # the default run folder names the algorithm and the preset
    cgm_lite.cli.main(["train", "--dataset", "hopper-medium-replay", "--algo", "cql"])
    assert seen["out_dir"] == Path("runs") / "hopper-medium-replay-cql-lesson-seed0"
    assert seen["cfg"] == preset("lesson", "cql") and seen["eval_every"] == 0


def test_quick_trains_the_demo_length_and_says_it_is_not_converged(monkeypatch, capsys, tmp_path):
    seen = []

    def fake_train_agent(ds, algo, cfg, seed, out_dir, eval_every, eval_episodes):
        seen.append(cfg)
        return TrainResult(cfg.train.steps, [0.1], 1.0, tmp_path / "checkpoint.pt", [])

    monkeypatch.setattr(cgm_lite.cli.agents, "train_agent", fake_train_agent)
    monkeypatch.setattr(cgm_lite.cli.agents, "load_dataset", lambda name, size, seed: "data")
    base = ["train", "--dataset", "hopper-medium-replay", "--algo", "cgm", "--out", str(tmp_path)]
    assert cgm_lite.cli.main(base) == 0
    assert cgm_lite.cli.main(base + ["--quick"]) == 0
    assert "NOT trained to convergence (the lesson preset trains 20000" in capsys.readouterr().out
    assert cgm_lite.cli.main(base + ["--quick", "--steps", "500"]) == 0  # --steps wins
    assert [c.train.steps for c in seen] == [20_000, QUICK_STEPS, 500] and QUICK_STEPS == 3000
    assert seen[1] == preset("lesson", "cgm").override({"train": {"steps": QUICK_STEPS}})


def test_the_precision_line_says_what_auto_picks_here_or_what_a_flag_forced(tmp_path):
    from cgm_lite.utils import choose_bf16
    A = cgm_lite.cli.agents
    args = parse("--out", str(tmp_path / "run"))
    assert A.precision_line(args, A.run_config(args)) == f"precision: {choose_bf16('auto')[1]}"
    forced = parse("--out", str(tmp_path / "run"), "--fp32")
    assert A.precision_line(forced, A.run_config(forced)) == "precision: fp32 (asked for)"
    bc = parse("--out", str(tmp_path / "run"), algo="bc")
    assert "MLP agents train in fp32" in A.precision_line(bc, A.run_config(bc))


def test_the_training_stage_is_estimated_from_updates_timed_here(tmp_path):
    """The pipeline times a few updates of the run's own model in its precision, and the training stage's
    estimate is updates x that (+ the evaluations), not a cost measured on another kind of machine."""
    A = cgm_lite.cli.agents
    args = parse("--out", str(tmp_path / "run"), "--steps", "100", "--eval-every", "0")
    cfg = A.run_config(args)
    sec = A.training_seconds_per_update(args, cfg)
    assert 1e-4 < sec < 5
    stages = dict((name, est) for name, _, est in A.pipeline_stages(args, cfg, per_update=0.5))
    assert stages["training"] == pytest.approx(100 * 0.5)
    table = dict((name, est) for name, _, est in A.pipeline_stages(args, cfg))
    assert table["training"] == pytest.approx(100 * A.SECONDS_PER_UPDATE["windows"])


def test_an_output_that_cannot_be_written_is_refused_before_any_work(tmp_path):
    a_file = tmp_path / "x.txt"
    a_file.write_text("keep")
    for argv, message in [(["train", "--dataset", "hopper-medium-replay", "--size", "2000", "--algo", "cgm",
                            "--steps", "5", "--out", str(a_file)], "--out .*x.txt is a file; give a folder"),
                          (["evaluate", "--checkpoint", str(tmp_path / "none.pt"), "--json", str(tmp_path)],
                           "--json .* is a folder; give a file name")]:
        p = subprocess.run([sys.executable, "-m", "cgm_lite", *argv], capture_output=True, text=True, timeout=300)
        assert p.returncode == 2 and re.search(message, p.stderr), p.stderr
        assert "fit V" not in p.stderr  # refused before the value fit
    assert a_file.read_text() == "keep"
