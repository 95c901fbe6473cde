"""Command-line flags built from the config dataclasses: help = the field's comment, aliases, changes."""
import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import cgm_lite.cli
from cgm_lite import config as C
from cgm_lite.cli.flags import config_changes, field_comments
from cgm_lite.config import GAEConfig, MDIConfig, PredictorConfig, TrainConfig, ValueConfig, preset

CONFIG_SOURCE = Path(C.__file__).read_text()
CLASSES = (ValueConfig, GAEConfig, PredictorConfig, MDIConfig, TrainConfig)


def comments_in_source(cls) -> dict[str, str]:
    """The trailing comment of each field line of ``cls`` in config.py, read with a regular expression."""
    body = CONFIG_SOURCE.split(f"class {cls.__name__}:", 1)[1].split("def __post_init__", 1)[0]
    out = {}
    for line in body.splitlines():
        m = re.match(r"^    (\w+): [^#]*#\s*(.*?)\s*$", line)
        if m:
            out[m.group(1)] = m.group(2)
    return out


def parse(*flags):
    return cgm_lite.cli.build_parser().parse_args(["train", "--dataset", "hopper-medium-replay",
                                                   "--algo", "cgm", *flags])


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
    # the sizes the data and --algo set are not flags
    for name in ("obs_dim", "act_dim", "conditioning", "cond_scale"):
        assert f"--model.{name}" not in text


def test_every_flag_carries_its_fields_help(monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", "200")
    with pytest.raises(SystemExit) as e:
        cgm_lite.cli.build_parser().parse_args(["train", "--help"])
    assert e.value.code == 0
    help_text = " ".join(capsys.readouterr().out.split())
    for section, cls in zip(C.STAGES, CLASSES):
        for name, comment in field_comments(cls).items():
            if section == "model" and name in ("obs_dim", "act_dim", "conditioning", "cond_scale"):
                continue
            assert f"--{section}.{name}" in help_text and " ".join(comment.split()) in help_text, name


def test_aliases_and_config_changes():
    args = parse("--steps", "7", "--lam", "0.3", "--value.sigma", "0.7", "--no-bf16")
    assert config_changes(args) == {"train": {"steps": 7, "bf16": False}, "gae": {"lam": 0.3},
                                    "value": {"sigma": 0.7}}
    assert config_changes(parse()) == {}  # nothing given: every setting stays the preset's
    assert config_changes(parse("--train.steps", "9", "--bf16")) == {"train": {"steps": 9, "bf16": True}}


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
