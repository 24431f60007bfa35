"""Feasibility and audit read each target's spectral type's table and say which
(docs/spectral_types.md section 8).

References: the same star assessed or audited with the packaged table of its type given
explicitly (grouping by type must not change a number), the nearest type by the Pecaut &
Mamajek (2013) dwarf sequence (K1 5170 K -> K2 5100 K), and section 6's physics (a K6 dwarf
needs a smaller star-sky differential than a G2 dwarf for the same budget).
"""
from __future__ import annotations

import astropy.units as u
import numpy as np
import pandas as pd
import pytest

from skyaware_sched.audit import audit_epochs
from skyaware_sched.feasibility import assess_feasibility
from skyaware_sched.tables import load_table
from skyaware_sched.targets import read_targets

ROWS = [("sun_twin", "G2V"), ("k1", "K1V"), ("k6", "K6V")]
NOTE = "K1 (5170 K) uses K2 (5100 K), the nearest available type"


@pytest.fixture(scope="module")
def list_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("types") / "same_star.csv"
    path.write_text("name,ra,dec,vmag,rv_kms,sptype\n" + "".join(
        f"{name},105.0,30.0,8.0,5.0,{sptype}\n" for name, sptype in ROWS))
    return path


@pytest.fixture(scope="module")
def feasibility(list_path):
    return assess_feasibility(read_targets(list_path), "kpno", instrument="neid-hr",
                              start="2027-03-18", end="2027-03-20", step=60 * u.min,
                              methods=["none"])


def test_feasibility_rows_name_their_table(feasibility):
    df = feasibility.table
    assert list(df["star_type"]) == ["G2", "K1", "K6"]
    assert list(df["table_sptype"]) == ["G2", "K2", "K6"]
    assert any(NOTE in n and ": k1" in n for n in feasibility.notes)
    assert "neid-hr__none__K6.npz" in feasibility.table_sources["none"]
    # section 6: a K6 dwarf tolerates a brighter sky than a G2 dwarf at the same V
    sky_v = df.set_index("target")["min_sky_minus_v_none"]
    assert sky_v["k6"] < sky_v["k1"] < sky_v["sun_twin"]
    assert df.set_index("target")["hours_under_budget"]["k6"] >= \
        df.set_index("target")["hours_under_budget"]["sun_twin"]


def test_feasibility_grouping_changes_no_number(feasibility, list_path):
    k6 = read_targets(list_path)[[2]]
    alone = assess_feasibility(k6, "kpno", instrument="neid-hr", start="2027-03-18",
                               end="2027-03-20", step=60 * u.min,
                               tables={"none": load_table("neid-hr", "none", sptype="K6")})
    mixed = feasibility.table.iloc[2]
    for key in ("hours_under_budget", "nights_under_budget", "min_sky_minus_v_none"):
        assert alone.table.iloc[0][key] == pytest.approx(mixed[key]), key


def test_audit_rows_name_their_table(list_path):
    # three epochs of each star on a moonlit night (the Moon 2 days before full)
    times = pd.date_range("2027-03-20T03:30", periods=3, freq="60min").strftime(
        "%Y-%m-%dT%H:%M:%S")
    df = pd.DataFrame([{"target": name, "time": t, "exptime_s": 600.0, "rv_ms": 0.0,
                        "rv_err_ms": 0.5} for name, _ in ROWS for t in times])
    res = audit_epochs(df, str(list_path), instrument="neid-hr", method="none")
    ep = res.epochs
    assert list(ep.groupby("target")["table_sptype"].first().loc[["sun_twin", "k1", "k6"]]) \
        == ["G2", "K2", "K6"]
    assert set(ep.loc[ep["target"] == "k1", "star_type"]) == {"K1"}
    assert any(NOTE in n for n in res.meta["target_notes"])
    assert "neid-hr/none/K6" in res.meta["tables"]
    by = ep.set_index(["target", "mid_utc"])["contamination_ms"]
    g2, k6 = by["sun_twin"].to_numpy(), by["k6"].to_numpy()
    assert np.all(k6 < g2)
    alone = audit_epochs(df[df["target"] == "k6"], str(list_path), instrument="neid-hr",
                         method="none",
                         table=load_table("neid-hr", "none", sptype="K6"))
    np.testing.assert_allclose(alone.epochs["contamination_ms"].to_numpy(), k6, rtol=1e-12)
