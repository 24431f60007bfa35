"""``skyaware-sched velocity``: output, JSON, and exit code 2 on bad input."""
from __future__ import annotations

import json
import subprocess
import sys

import astropy.units as u
import numpy as np

from skyaware_sched import velocity as V
from skyaware_sched.cli import main
from skyaware_sched.targets import demo_targets


def test_velocity_json_matches_the_library(capsys):
    assert main(["velocity", "--targets", "demo", "--site", "kpno",
                 "--time", "2027-03-15T06:00", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    t = demo_targets()
    assert len(out["targets"]) == len(t)
    dv = V.velocity_separation(t, "2027-03-15T06:00", "kpno", "moon").to_value(u.km / u.s)[:, 0]
    got = np.array([row["dv_moon_kms"] for row in out["targets"]])
    assert np.abs(got - dv).max() < 1e-5  # 1 cm/s: the CLI uses the astropy z_b path
    row = out["targets"][0]
    assert row["dv_moon_kms"] == row["dv_moon_kms"]  # not NaN
    assert abs(row["dv_moon_kms"] - (out["v_moon_kms"] - row["v_star_kms"])) < 1e-12
    assert row["dv_moon_lo_kms"] < row["dv_moon_kms"] < row["dv_moon_hi_kms"]


def test_velocity_table_and_unknown_rv(tmp_path, capsys):
    p = tmp_path / "t.csv"
    p.write_text("name,ra,dec,vmag,rv_kms\nwith_rv,100,20,5,10\nno_rv,150,20,5,\n")
    assert main(["velocity", "--targets", str(p), "--time", "2027-03-15T06:00"]) == 0
    text = capsys.readouterr().out
    assert "with_rv" in text and "no RV" in text and "unknown" in text
    assert "positive = receding" in text


def test_velocity_bad_input_exit_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("name,ra,dec,vmag\nx,10,nan,5\n")
    cases = [["--targets", str(bad), "--time", "2027-03-15T06:00"],
             ["--time", "not-a-time"],
             ["--site", "nowhere", "--time", "2027-03-15T06:00"],
             ["--targets", str(tmp_path / "missing.csv"), "--time", "2027-03-15T06:00"]]
    for extra in cases:
        proc = subprocess.run([sys.executable, "-m", "skyaware_sched.cli", "velocity", *extra],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, (extra, proc.stderr)
        assert "Traceback" not in proc.stderr and "error" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "skyaware_sched.cli", "velocity", "--targets",
                           str(bad), "--time", "2027-03-15T06:00"], capture_output=True,
                          text=True, timeout=120)
    assert "row 1" in proc.stderr and "dec" in proc.stderr


def test_velocity_cli_runs_offline(no_network, capsys):
    assert main(["velocity", "--time", "2027-03-15T06:00", "--site", "maunakea"]) == 0
    assert "v_moon" in capsys.readouterr().out
