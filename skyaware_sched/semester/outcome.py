"""What a semester plan concludes for the program, from a run's outputs or a SemesterPlan:
:class:`SemesterOutcome` and its :meth:`~SemesterOutcome.verdict` (what ``feasibility``
reports at the program level when it is given the plan)."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ..errors import InputError
from ..outputs import read_csv

__all__ = ["SemesterOutcome", "read_outcome", "outcome_of", "check_same_setup",
           "PROGRAM_VERDICTS"]

#: the program-level verdicts, from best to worst
PROGRAM_VERDICTS = ("feasible", "at risk", "oversubscribed")
#: limiting reasons that a target has alone, whatever the others do
_ALONE = ("no magnitude", "never observable", "never under budget", "its windows allow")


@dataclass
class SemesterOutcome:
    """``program`` (program.json) and ``completion`` (completion.csv) of a semester plan;
    ``source`` where they came from."""

    program: dict
    completion: pd.DataFrame
    source: str = ""

    def verdict(self) -> tuple[str, str]:
        """(verdict, reason) for the program: ``feasible`` when every request is planned;
        ``at risk`` when the only shortfalls are targets that cannot meet their request even
        alone (windows, budget, cadence); ``oversubscribed`` when targets lose visits to
        each other (the telescope time is short)."""
        c = self.completion
        requested, planned = int(c["requested"].sum()), int(c["planned"].sum())
        short = c[c["planned"] < c["requested"]]
        alone = short["limiting_reason"].astype(str).str.startswith(_ALONE)
        weather = (f"expected with the weather {c['expected_visits'].sum():.0f} visits, "
                   f"mean p_complete {c['p_complete'].mean():.2f}")
        if short.empty:
            return "feasible", f"all {requested} requested visits planned; {weather}"
        if alone.all():
            return "at risk", (f"{planned} of {requested} visits planned; {len(short)} "
                               f"target(s) cannot meet their request even alone (windows, "
                               f"budget, cadence); {weather}")
        return "oversubscribed", (f"{planned} of {requested} visits planned; "
                                  f"{int((~alone).sum())} target(s) lose visits to others "
                                  f"(telescope time); {weather}")

    def figures(self) -> dict:
        """The plan's program figures that feasibility's program.json carries."""
        c = self.completion
        verdict, reason = self.verdict()
        return {"program_verdict": verdict, "program_reason": reason,
                "semester_plan": self.source,
                "visits_requested": int(c["requested"].sum()),
                "visits_planned": int(c["planned"].sum()),
                "expected_visits": float(c["expected_visits"].sum()),
                "mean_p_complete": float(c["p_complete"].mean()) if len(c) else 0.0,
                "semester_gap": self.program.get("solver", {}).get("gap")}


def read_outcome(plan_dir) -> SemesterOutcome:
    """The outcome of a ``skyaware-sched semester`` run from its output directory."""
    plan_dir = Path(plan_dir)
    files = [plan_dir / "program.json", plan_dir / "completion.csv"]
    if not all(f.is_file() for f in files):
        raise InputError("not a semester plan (program.json and completion.csv expected; "
                         "run skyaware-sched semester)", file=plan_dir,
                         field="--semester-plan")
    program = json.loads(files[0].read_text())
    completion = read_csv(files[1], dtype={"target": str})
    needed = {"target", "requested", "planned", "p_complete", "expected_visits",
              "limiting_reason"}
    missing = sorted(needed - set(completion.columns))
    if missing:
        raise InputError(f"completion.csv lacks {', '.join(missing)}", file=files[1],
                         field="--semester-plan")
    return SemesterOutcome(program=program, completion=completion, source=str(plan_dir))


def outcome_of(plan) -> SemesterOutcome:
    """The outcome of a :class:`~skyaware_sched.semester.SemesterPlan` in memory."""
    return SemesterOutcome(program=plan.program(), completion=plan.completion.copy(),
                           source="(in memory)")



def check_same_setup(program: dict, site_id: str, instrument_id: str, source) -> None:
    """InputError unless the plan's ``program`` (program.json) is for this site and
    instrument (a plan's windows mean nothing at another telescope)."""
    for key, ours in (("site", site_id), ("instrument", instrument_id)):
        if program.get(key) != ours:
            raise InputError(f"the semester plan is for {key} {program.get(key)!r}, not "
                             f"{ours!r}", file=source or None, field="--semester-plan")
