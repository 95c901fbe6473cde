import io
import json
import re
import sys

import numpy as np
import pytest

from cgm_lite import utils


def test_atomic_write_replaces_and_leaves_no_temp(tmp_path):
    p = tmp_path / "sub" / "f.json"
    utils.atomic_write_json(p, {"a": 1})
    utils.atomic_write_json(p, {"a": 2})
    assert json.loads(p.read_text()) == {"a": 2}
    assert [x.name for x in p.parent.iterdir()] == ["f.json"]


def test_atomic_write_failure_keeps_old_file(tmp_path):
    p = tmp_path / "f.json"
    utils.atomic_write_json(p, {"a": 1})
    with pytest.raises(TypeError):
        utils.atomic_write_json(p, {"a": object()})  # not serialisable: fails before any write
    assert json.loads(p.read_text()) == {"a": 1}


def test_set_seed_repeats_numbers():
    import torch
    utils.set_seed(3)
    a = (np.random.rand(), torch.rand(1).item())
    utils.set_seed(3)
    assert a == (np.random.rand(), torch.rand(1).item())


def test_write_result_records_how_it_ran(tmp_path):
    out = utils.write_result(tmp_path / "r.json", {"speed": 1.5})
    saved = json.loads((tmp_path / "r.json").read_text())
    assert saved == out and saved["speed"] == 1.5
    assert {"machine", "torch_threads", "load_average_at_end", "command"} <= set(saved)


def test_write_result_prints_a_short_result_and_only_the_path_of_a_long_one(tmp_path, capsys):
    utils.write_result(tmp_path / "short.json", {"speed": 1.5})
    assert json.loads(capsys.readouterr().out)["speed"] == 1.5
    utils.write_result(tmp_path / "long.json", {"runs": ["x" * 100] * (utils.PRINT_RESULT_CHARS // 100)})
    printed = capsys.readouterr().out
    assert printed.startswith(f"wrote {tmp_path / 'long.json'} (") and "xxx" not in printed
    assert len(json.loads((tmp_path / "long.json").read_text())["runs"]) == utils.PRINT_RESULT_CHARS // 100


def test_stopwatch_counts_wall_and_cpu_seconds_apart(monkeypatch):
    wall, cpu = iter([100.0, 103.26, 103.26]), iter([50.0, 50.94, 50.94])
    monkeypatch.setattr(utils.time, "time", lambda: next(wall))
    monkeypatch.setattr(utils.time, "process_time", lambda: next(cpu))
    clock = utils.Stopwatch()  # reads 100.0 / 50.0
    assert clock.seconds == 3.3 and clock.cpu_seconds == 0.9  # 3.26 s wall, 0.94 s CPU, rounded to 0.1 s
    assert clock.times() == {"seconds": 3.3, "cpu_seconds": 0.9}


def test_stopwatch_leaves_out_time_the_process_spent_waiting():
    import time
    clock = utils.Stopwatch()
    time.sleep(0.3)
    assert clock.seconds >= 0.3 and clock.cpu_seconds < 0.2


# ----------------------------------------------------------------------------- check_arg

def test_check_arg_returns_accepted_values_unchanged():
    assert utils.check_arg("steps", 5, integer=True, lo=1) == 5
    assert utils.check_arg("steps", np.int64(5), integer=True, lo=1) == 5  # numpy integers are integers
    assert utils.check_arg("lr", 1e-3, lo=0.0, lo_open=True) == 1e-3
    assert utils.check_arg("lr", 2, lo=0.0, lo_open=True) == 2            # an int is a number
    assert utils.check_arg("lam", 0.0, lo=0.0, hi=1.0) == 0.0             # closed ends are inside
    assert utils.check_arg("lam", 1.0, lo=0.0, hi=1.0) == 1.0
    assert utils.check_arg("mode", "act", choices=("act", "none")) == "act"
    assert utils.check_arg("x", -1e300) == -1e300                         # no bounds: any finite number
    obj = [1]
    assert utils.check_arg("obj", obj, choices=([1], [2])) is obj


@pytest.mark.parametrize("value, kw, message", [
    # a bool is refused even where an integer or a number is asked for (True == 1 in Python)
    (True, dict(integer=True, lo=1), "steps must be a positive integer, got True"),
    (False, dict(lo=0.0), "steps must be a number >= 0.0, got False"),
    # a float where an integer is required, even a whole one
    (2.5, dict(integer=True, lo=1), "steps must be a positive integer, got 2.5"),
    (3.0, dict(integer=True, lo=1), "steps must be a positive integer, got 3.0"),
    (-1, dict(integer=True, lo=0), "steps must be a non-negative integer, got -1"),
    (0, dict(integer=True, lo=1), "steps must be a positive integer, got 0"),
    (7, dict(integer=True, lo=1, hi=5), "steps must be an integer in [1, 5], got 7"),
    # out of range, open and closed ends
    (0.0, dict(lo=0.0, lo_open=True), "steps must be a number > 0.0, got 0.0"),
    (-0.1, dict(lo=0.0), "steps must be a number >= 0.0, got -0.1"),
    (1.0, dict(lo=0.0, hi=1.0, hi_open=True), "steps must be a number in [0.0, 1.0), got 1.0"),
    (0.0, dict(lo=0.0, hi=1.0, lo_open=True), "steps must be a number in (0.0, 1.0], got 0.0"),
    (1.5, dict(lo=0.0, hi=1.0), "steps must be a number in [0.0, 1.0], got 1.5"),
    (2.0, dict(hi=1.0, hi_open=True), "steps must be a number < 1.0, got 2.0"),
    (2.0, dict(hi=1.0), "steps must be a number <= 1.0, got 2.0"),
    # not finite
    (float("nan"), dict(), "steps must be a number, got nan"),
    (float("nan"), dict(lo=0.0, hi=1.0), "steps must be a number in [0.0, 1.0], got nan"),
    (float("inf"), dict(lo=0.0), "steps must be a number >= 0.0, got inf"),
    # not a number at all
    ("0.5", dict(lo=0.0), "steps must be a number >= 0.0, got '0.5'"),
    (None, dict(integer=True, lo=1), "steps must be a positive integer, got None"),
])
def test_check_arg_messages(value, kw, message):
    with pytest.raises(ValueError) as e:
        utils.check_arg("steps", value, **kw)
    assert str(e.value) == message


def test_check_arg_bad_choice_lists_the_choices_and_the_hint():
    with pytest.raises(ValueError) as e:
        utils.check_arg("normalize", "zscore", choices=("act", "none"))
    assert str(e.value) == "normalize must be one of 'act', 'none', got 'zscore'"
    with pytest.raises(ValueError) as e:
        utils.check_arg("ablation", "z", choices=("a", "b"), what="or None (the full CGM)")
    assert str(e.value) == "ablation must be one of 'a', 'b' (or None (the full CGM)), got 'z'"
    with pytest.raises(ValueError) as e:
        utils.check_arg("sigma", 1.0, lo=0.0, hi=1.0, lo_open=True, hi_open=True, what="0.5 = mean")
    assert str(e.value) == "sigma must be a number in (0.0, 1.0) (0.5 = mean), got 1.0"


# ----------------------------------------------------------------------------- progress for logs

LINE = re.compile(r"^train: (\d+)/(\d+) \((\d+)%\), [\d.]+/s, [\d.na]+ min left(.*)$")


@pytest.mark.parametrize("total", [100, 1000, 37])
def test_line_progress_writes_a_line_every_5_percent(total):
    buf = io.StringIO()
    bar = utils.LineProgress(total, desc="train", file=buf)
    for _ in range(total):
        bar.update(1)
    bar.close()
    lines = buf.getvalue().splitlines()
    assert 19 <= len(lines) <= 21  # 5 %, 10 %, ... 100 %
    parsed = [LINE.match(ln) for ln in lines]
    assert all(parsed), lines
    done = [int(m.group(1)) for m in parsed]
    assert done == sorted(done) and done[-1] == total and int(parsed[-1].group(3)) == 100
    pct = [100 * d / total for d in done]
    assert all(b - a <= 5 + 100 / total for a, b in zip([0] + pct, pct))  # no gap much over 5 %
    assert all("left" in ln for ln in lines)


def test_line_progress_resumed_counts_from_initial_and_shows_the_postfix():
    buf = io.StringIO()
    bar = utils.LineProgress(200, initial=100, desc="train", file=buf)
    bar.set_postfix(loss="0.1234", score=7)
    for _ in range(100):
        bar.update(1)
    lines = buf.getvalue().splitlines()
    assert 9 <= len(lines) <= 11  # from 50 % to 100 %
    assert lines[0].startswith("train: 110/200 (55%)") and lines[-1].startswith("train: 200/200 (100%)")
    assert lines[-1].endswith("min left, loss=0.1234, score=7") and "0.0 min left" in lines[-1]


def test_line_progress_big_steps_and_the_default_file(capsys):
    bar = utils.LineProgress(10, desc="x")
    bar.update(3)  # 30 %: one line, not six
    bar.update(7)
    err = capsys.readouterr().err.splitlines()
    assert [ln.split(" (")[0] for ln in err] == ["x: 3/10", "x: 10/10"]


def test_progress_bar_is_lines_in_a_log_and_tqdm_on_a_terminal(monkeypatch):
    from tqdm.auto import tqdm

    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.delitem(sys.modules, "ipykernel", raising=False)
    monkeypatch.setattr(sys, "stderr", io.StringIO())  # a log file or a pipe
    bar = utils.progress_bar(50, 10, "fit")
    assert isinstance(bar, utils.LineProgress) and (bar.total, bar.n, bar.desc) == (50, 10, "fit")
    off = utils.progress_bar(50, disable=True)
    assert isinstance(off, tqdm) and off.disable
    off.close()
    monkeypatch.setattr(sys, "stderr", Tty())  # a terminal
    bar = utils.progress_bar(50, 0, "fit")
    assert isinstance(bar, tqdm) and not isinstance(bar, utils.LineProgress)
    bar.close()
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    monkeypatch.setitem(sys.modules, "ipykernel", object())  # in a notebook
    bar = utils.progress_bar(50, 0, "fit")
    assert isinstance(bar, tqdm)
    bar.close()


class Clock:
    """A hand-moved time.time for the progress displays."""

    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def test_staged_progress_time_left_by_hand(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(utils.time, "time", clock)
    buf = io.StringIO()
    sp = utils.StagedProgress([("data", "generating", 0.0), ("fit", "fit V", 40.0), ("relabel", None, 5.0),
                               ("train", "training", 100.0)], file=buf, tty=False)
    with sp:
        sp.start("data")
        assert sp.seconds_left() == pytest.approx(145.0)  # nothing finished yet: the estimates
        bar = utils.progress_bar(200, 0, "fit V (sigma=0.5)")  # a part of the display, opening "fit"
        assert bar is sp and sp.current == "fit" and sp.actual == {"data": 0.0}
        clock.t += 20.0
        bar.update(100)  # 100 of 200 in 20 s: 20 s left in "fit", then 5 + 100 estimated
        assert sp.seconds_left() == pytest.approx(20.0 + 105.0)
        assert sp.fraction() == pytest.approx(20.0 / (20.0 + 125.0))
        clock.t += 60.0  # "fit" took 80 s against 40 estimated: this machine is 2x slower
        bar.close()
        clock.t += 5.0  # relabel has no bar: the time from the end of "fit" to the next bar is its
        bar = utils.progress_bar(1000, 0, "training CGM")
        assert sp.current == "train" and sp.actual["fit"] == pytest.approx(80.0)
        assert sp.actual["relabel"] == pytest.approx(5.0)
        assert sp.speed() == pytest.approx(2.0)
        assert sp.seconds_left() == pytest.approx(200.0)  # no rate measured yet in "train": 2 x 100
        clock.t += 50.0
        bar.update(500)
        assert sp.seconds_left() == pytest.approx(50.0)  # its own rate: 500 left at 10/s
    assert sp.current is None and sp.actual["train"] == pytest.approx(50.0)
    lines = buf.getvalue().splitlines()
    assert lines[0] == "[1/4 data] | all stages 0%, 2.4 min left"
    assert "[4/4 train] training CGM 500/1000 | all stages 73%, 0.8 min left" in lines  # 135 s of 185
    assert utils._STAGED is None and not isinstance(utils.progress_bar(5, 0, "fit V"), utils.StagedProgress)


def test_staged_progress_refuses_an_unknown_stage():
    sp = utils.StagedProgress([("a", None, 1.0)], file=io.StringIO(), tty=False)
    with pytest.raises(ValueError, match=r"unknown stage 'b'; the stages: a"):
        sp.start("b")


def test_cpu_description_names_the_model_and_the_bf16_units():
    amx = "processor\t: 0\nmodel name\t: Intel Xeon Platinum 8488C\nflags\t\t: fpu avx2 avx512f amx_bf16 amx_tile\n"
    old = "processor\t: 0\nmodel name\t: Intel(R) Xeon(R) Processor @ 2.00GHz\nflags\t\t: fpu avx2 avx512f\n"
    assert utils.cpu_description(amx) == "Intel Xeon Platinum 8488C, bf16 units: amx_bf16"
    assert utils.cpu_description(old) == "Intel(R) Xeon(R) Processor @ 2.00GHz, no bf16 units"
    assert "bf16" in utils.cpu_description()  # this machine's, from /proc/cpuinfo
    assert utils.has_bf16_units(utils.cpu_description(amx)) and not utils.has_bf16_units(utils.cpu_description(old))


def test_the_machine_kind_names_the_model_and_the_simd_flags():
    info = "model name\t: Some CPU @ 2GHz\nflags\t\t: fpu avx2 fma sse4_2 avx512f\n"
    assert utils.machine_kind(info) == "Some CPU @ 2GHz, no bf16 units (avx512f avx2 fma)"
    assert utils.machine_kind("model name\t: Old CPU\nflags\t: sse2\n") == "Old CPU, no bf16 units (no SIMD flags read)"


def test_a_stage_timed_on_this_machine_is_not_rescaled_by_the_others_speed():
    # "gen" estimated 40 s but took 80 s: the machine looks 2x slower than the reference costs
    p = utils.StagedProgress([("gen", None, 40.0), ("fit", None, 50.0), ("training", None, 100.0)],
                             file=io.StringIO(), tty=False, measured=("training",))
    p.actual = {"gen": 80.0}
    assert p.speed() == 2.0
    assert p.seconds_left() == pytest.approx(2.0 * 50.0 + 100.0)  # fit rescaled, training as timed
    q = utils.StagedProgress([("gen", None, 40.0), ("fit", None, 50.0), ("training", None, 100.0)],
                             file=io.StringIO(), tty=False)
    q.actual = {"gen": 80.0}
    assert q.seconds_left() == pytest.approx(2.0 * 150.0)


def test_error_line_says_what_an_exception_was_even_without_a_message():
    assert utils.error_line(ValueError("first\nsecond\n")) == "first"
    assert utils.error_line(ValueError("first\n\nsecond\n"), last=True) == "second"
    assert utils.error_line(EOFError()) == "EOFError" and utils.error_line(RuntimeError("  \n ")) == "RuntimeError"
    assert utils.error_line(ValueError("x" * 500), limit=10) == "x" * 10


def test_check_writable_refuses_a_file_for_a_folder_a_folder_for_a_file_and_a_read_only_place(tmp_path):
    import os
    f = tmp_path / "a.txt"
    f.write_text("keep")
    with pytest.raises(ValueError, match="is a file; give a folder"):
        utils.check_writable(f, "--out", folder=True)
    with pytest.raises(ValueError, match="is a folder; give a file name"):
        utils.check_writable(tmp_path, "--json", folder=False)
    with pytest.raises(ValueError, match="cannot be made: .*a.txt is a file"):
        utils.check_writable(f / "sub" / "run", "--out", folder=True)
    assert utils.check_writable(tmp_path / "new" / "run", "--out", folder=True) == tmp_path / "new" / "run"
    assert not (tmp_path / "new").exists() and f.read_text() == "keep"  # nothing made, nothing lost
    assert list(tmp_path.glob("**/.write-probe-*")) == []


def test_check_writable_refuses_a_read_only_folder(tmp_path):
    import os
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o500)
    try:
        if os.access(ro, os.W_OK):  # root writes anywhere: the refusal cannot be seen here
            pytest.skip("running as root: a read-only folder is writable")
        with pytest.raises(ValueError, match="cannot be written"):
            utils.check_writable(ro / "run", "--out", folder=True)
    finally:
        os.chmod(ro, 0o700)
    assert list(tmp_path.glob("**/.write-probe-*")) == []
