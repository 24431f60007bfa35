"""Hard edges: every option and resource is bounded, and every bad value or file is one
clear line with exit code 2, before any work and with nothing written."""
from __future__ import annotations

import math

import astropy.units as u
import numpy as np
import pytest

from skyaware_sched import InputError
from skyaware_sched import limits
from skyaware_sched.cli import main
from skyaware_sched.nightly import plan_night
from skyaware_sched.simulate import simulate_grid
from skyaware_sched.targets import demo_targets, read_targets


def test_bounds_take_their_edges_and_refuse_the_rest():
    assert limits.check(0.1, limits.QUEUE_STEP_MIN, "--step") == 0.1
    assert limits.check(60, limits.QUEUE_STEP_MIN, "--step") == 60.0
    assert limits.check("3", limits.WORKERS, "--workers") == 3
    assert limits.check(None, limits.EXPTIME_S, "--exptime") is None
    for value, bound in ((0.0, limits.BUDGET_MS), (math.inf, limits.BUDGET_MS),
                         (math.nan, limits.TIME_LIMIT_S), (2.5, limits.WORKERS),
                         (0, limits.WORKERS), (-1, limits.OBSERVED_VISITS),
                         (limits.MAX_VISITS_PER_NIGHT + 1, limits.OBSERVED_VISITS),
                         (2 ** 31, limits.SEED), ("many", limits.REALIZATIONS)):
        with pytest.raises(InputError, match="--x"):
            limits.check(value, bound, "--x")


BINARY = bytes(range(256)) * 8


def _with_files(argv, tmp_path):
    """``argv`` with ``{binary}`` (a binary file) and ``{dir}`` (a directory) made real."""
    (tmp_path / "binary.toml").write_bytes(BINARY)
    (tmp_path / "dir").mkdir()
    return [a.format(binary=tmp_path / "binary.toml", dir=tmp_path / "dir") for a in argv]


@pytest.mark.parametrize("argv, words", [
    (["queue", "--night", "2027-03-20", "--budget", "inf"], "--budget"),
    (["queue", "--night", "2027-03-20", "--step", "inf"], "--step"),
    (["queue", "--night", "2027-03-20", "--step", "0.001"], "--step"),
    (["queue", "--night", "2027-03-20", "--workers", "-3"], "--workers"),
    (["queue", "--night", "2027-03-20", "--deterministic-time", "-1"], "--deterministic-time"),
    (["queue", "--night", "2027-03-20", "--time-limit", "nan"], "--time-limit"),
    (["queue", "--night", "2027-03-20", "--seed", str(2 ** 40)], "--seed"),
    (["queue", "--night", "2027-03-20", "--observed", "tau Cet:-2"], "--observed"),
    (["queue", "--night", "2027-03-20", "--site", "{binary}"], "not a text file"),
    (["queue", "--night", "2027-03-20", "--instrument", "{binary}"], "not a text file"),
    (["queue", "--night", "2027-03-20", "--site", "{dir}"], "is a directory"),
    (["queue", "--night", "2027-03-20", "--now", "half past nine"], "as a time"),
    (["audit", "--epochs", "{binary}", "--exptime", "-3"], "--exptime"),
    (["audit", "--epochs", "{binary}", "--budget", "inf"], "--budget"),
    (["feasibility", "--targets", "demo", "--start", "2027-04-01", "--end", "2027-04-02",
      "--step", "inf"], "--step"),
    (["feasibility", "--targets", "demo", "--start", "2027-04-01", "--end", "2027-04-02",
      "--workers", "-3"], "--workers"),
    (["demo", "--time-limit", "-5"], "--time-limit"),
])
def test_bad_options_and_files_are_one_line_exit_2_nothing_written(tmp_path, capsys, argv,
                                                                     words):
    argv = _with_files(argv, tmp_path)
    out = tmp_path / "out"
    assert main(argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["binary.toml", "dir"]


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--vmag", "8", "--sky", "20", "--engine", "montecarlo", "--realizations",
      "1000000000"], "--realizations"),
    (["simulate", "--vmag", "8", "--sky", "20", "--dv", "-30:30:0.0001"], "600,001 dv values"),
    (["simulate", "--vmag", "8", "--sky", "20", "--exptime", "-3"], "--exptime"),
    (["tables", "build", "--workers", "-3"], "--workers"),
    (["tables", "build", "--config", "{binary}", "--out", "{dir}/t"], "not a text file"),
    (["tables", "show", "--file", "{dir}"], "is a directory"),
    (["sky", "--site", "kpno", "--time", "2027-13-45", "--ra", "10", "--dec", "10"],
     "as a time"),
    (["velocity", "--time", "tomorrow"], "as a time"),
])
def test_commands_without_outputs_refuse_in_one_line(tmp_path, capsys, argv, words):
    assert main(_with_files(argv, tmp_path)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert "Traceback" not in err[0] and "did not match any of the formats" not in err[0]
    assert list((tmp_path / "dir").iterdir()) == []


def test_the_library_bounds_what_the_api_and_the_app_can_ask(tmp_path):
    rows = "".join(f"S{i},{(i * 1.3) % 360:.2f},{(i % 60) - 20},7.0,10.0\n" for i in range(300))
    (tmp_path / "many.csv").write_text("name,ra,dec,vmag,rv_kms\n" + rows)
    many = read_targets(tmp_path / "many.csv")
    with pytest.raises(InputError, match=r"300 targets x \d+ slots = .* night-grid cells"):
        plan_night(many, "2027-03-20", step=0.1 * u.min, baselines=())
    with pytest.raises(InputError, match="num_workers"):
        plan_night(demo_targets(), "2027-03-20", num_workers=0, baselines=())
    with pytest.raises(InputError, match="realizations"):
        simulate_grid("neid-hr", "none", [8.0], [20.0], [1.0], engine="montecarlo",
                      realizations=10 ** 9)
    with pytest.raises(InputError, match="simulation cells"):
        simulate_grid("neid-hr", "none", np.linspace(6, 12, 200), np.linspace(16, 22, 200),
                      np.linspace(-30, 30, 200))
