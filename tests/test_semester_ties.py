"""The semester plan's ties to the rest: ``queue --semester-plan DIR`` takes a night's planned
visits as its requests, and ``feasibility``'s program-level verdict is the plan's. One small
semester run (8 demo stars written here as a KPF-CC request list, 3 nights at Kitt Peak)
feeds both."""
import json

import pandas as pd
import pytest

from skyaware_sched.cli import main
from skyaware_sched.semester import SemesterOutcome
from skyaware_sched.targets import demo_targets

START, END = "2027-03-01", "2027-03-03"
SITE = ["--site", "kpno", "--instrument", "neid-hr"]


@pytest.fixture(scope="module")
def semester_dir(tmp_path_factory):
    """A semester plan written by the CLI, and the request list it planned."""
    tmp = tmp_path_factory.mktemp("ties")
    d = demo_targets().table.iloc[:8]
    req = tmp / "requests.csv"
    pd.DataFrame({"starname": d["name"], "ra": d["ra"], "dec": d["dec"], "vmag": d["vmag"],
                  "rv_kms": d["rv_kms"], "exptime": 600.0, "n_exp": 1, "n_inter_max": 2,
                  "tau_inter": 1, "n_intra_max": 1,
                  "priority": [1, 2, 3, 1, 2, 3, 1, 2]}).to_csv(req, index=False)
    out = tmp / "plan"
    rc = main(["semester", *SITE, "--targets", str(req), "--start", START, "--end", END,
               "--out", str(out), "--time-limit", "5", "--seed", "2", "--weather-runs", "5",
               "--workers", "1"])
    assert rc == 0
    return req, out


def test_queue_takes_tonights_planned_visits(semester_dir, tmp_path, capsys):
    req, plan_dir = semester_dir
    plan = pd.read_csv(plan_dir / "semester_plan.csv")
    night = plan["night"].iloc[0]
    planned = plan[plan["night"] == night].groupby("target").size()
    assert len(planned) >= 2
    out = tmp_path / "q"
    rc = main(["queue", *SITE, "--targets", str(req), "--night", night, "--semester-plan",
               str(plan_dir), "--no-baselines", "--time-limit", "10", "--workers", "1",
               "--deterministic-time", "5", "--out", str(out), "--json"])
    assert rc == 0
    q = json.loads(capsys.readouterr().out)
    done = pd.Series([e["target"] for e in q["exposures"]]).value_counts()
    unscheduled = {u["target"] for u in q["unscheduled"]}
    # only the planned targets are requested: the others are left out, not "unscheduled"
    assert set(done.index) | unscheduled <= set(planned.index)
    assert any("semester plan" in n for n in q["notes"])
    # the semester's visits passed the exact 1-minute check with the same overheads, so
    # they are themselves a valid queue for the night: the optimal queue does them all
    assert q["solver"]["status"] == "OPTIMAL"
    assert done.sort_index().to_dict() == planned.sort_index().to_dict()


@pytest.mark.parametrize("change, message", [
    ({"--night": "2027-03-05"}, "no visits on the night"),
    ({"--site": "ldt"}, "is for site 'kpno'"),
    ({"--semester-plan": None}, "not a semester plan"),
])
def test_queue_refuses_a_plan_that_does_not_fit(semester_dir, tmp_path, capsys, change,
                                                message):
    req, plan_dir = semester_dir
    opts = {"--site": "kpno", "--night": START, "--semester-plan": str(plan_dir)}
    opts.update({k: v or str(tmp_path) for k, v in change.items()})
    out = tmp_path / "q"
    argv = ["queue", "--instrument", "neid-hr", "--targets", str(req), "--no-baselines",
            "--out", str(out)]
    for k, v in opts.items():
        argv += [k, v]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_feasibility_program_verdict_is_the_plans(semester_dir, tmp_path, capsys):
    req, plan_dir = semester_dir
    completion = pd.read_csv(plan_dir / "completion.csv")
    out = tmp_path / "f"
    rc = main(["feasibility", *SITE, "--targets", str(req), "--start", START, "--end", END,
               "--methods", "none", "--semester-plan", str(plan_dir), "--out", str(out)])
    assert rc == 0
    assert "program: " in capsys.readouterr().out
    prog = json.loads((out / "program.json").read_text())
    assert prog["visits_requested"] == completion["requested"].sum()
    assert prog["visits_planned"] == completion["planned"].sum()
    # the plan's only shortfalls are stars that are never up in March evenings: that is
    # "at risk" (no competition), and per-target feasibility finds the same stars
    # unobservable on its own grid
    short = set(completion.loc[completion["planned"] < completion["requested"], "target"])
    assert short and prog["program_verdict"] == "at risk"
    table = pd.read_csv(out / "feasibility.csv")
    assert set(table.loc[table["verdict"] == "unobservable", "target"]) == short
    assert "**at risk**" in (out / "report.md").read_text()
    # per-target figures keep their meaning: the same with or without the plan
    plain = tmp_path / "f0"
    assert main(["feasibility", *SITE, "--targets", str(req), "--start", START, "--end", END,
                 "--methods", "none", "--out", str(plain)]) == 0
    pd.testing.assert_frame_equal(pd.read_csv(plain / "feasibility.csv"), table)
    assert json.loads((plain / "program.json").read_text())["program_verdict"] == \
        "not assessed"
    # a plan of other targets: refused before the work, one line, nothing written
    other = tmp_path / "other.csv"
    pd.read_csv(req).iloc[:5].to_csv(other, index=False)
    bad = tmp_path / "bad"
    assert main(["feasibility", *SITE, "--targets", str(other), "--start", START, "--end",
                 END, "--semester-plan", str(plan_dir), "--out", str(bad)]) == 2
    assert "other targets" in capsys.readouterr().err and not bad.exists()


def completion_rows(*rows):
    return pd.DataFrame(rows, columns=["target", "requested", "planned", "p_complete",
                                       "expected_visits", "limiting_reason"])


def test_program_verdicts():
    full = SemesterOutcome({}, completion_rows(("a", 4, 4, 0.9, 3.6, "complete"),
                                               ("b", 2, 2, 1.0, 2.0, "complete")))
    assert full.verdict()[0] == "feasible"
    alone = SemesterOutcome({}, completion_rows(
        ("a", 4, 4, 0.9, 3.6, "complete"),
        ("b", 6, 3, 0.0, 2.5, "its windows allow 3 visits at its cadence")))
    assert alone.verdict()[0] == "at risk"
    crowded = SemesterOutcome({}, completion_rows(
        ("a", 4, 4, 0.9, 3.6, "complete"),
        ("b", 6, 3, 0.0, 2.5, "its windows allow 3 visits at its cadence"),
        ("c", 5, 1, 0.0, 0.8, "lost to other targets (telescope time)")))
    verdict, reason = crowded.verdict()
    assert verdict == "oversubscribed" and "8 of 15 visits" in reason
