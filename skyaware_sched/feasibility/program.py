"""The program-level verdict: from the semester plan, which plans all the targets together.

Per-target feasibility cannot say whether the program as a whole fits: targets compete for
the same nights. Given a semester plan (``skyaware-sched semester``: a SemesterPlan, its
output directory, or a SemesterOutcome), the program verdict is the plan's
(:meth:`~skyaware_sched.semester.SemesterOutcome.verdict`: feasible, at risk,
oversubscribed) with its figures; the per-target figures keep their meaning. Without one
the verdict is "not assessed" and says how to get it.
"""
from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..semester import SemesterOutcome, check_same_setup, outcome_of, read_outcome

__all__ = ["load_semester", "program_verdict", "NOT_ASSESSED"]

NOT_ASSESSED = ("not assessed: the targets compete for the same nights; plan them together "
                "with skyaware-sched semester and pass its output directory "
                "(--semester-plan DIR)")


def load_semester(semester, target_names, site_id: str, instrument_id: str):
    """The SemesterOutcome of ``semester`` (None, a directory, a SemesterPlan or a
    SemesterOutcome), checked against the feasibility run: the same site, instrument and
    targets (InputError otherwise); None stays None."""
    if semester is None:
        return None
    if isinstance(semester, (str, Path)):
        outcome = read_outcome(semester)
    elif isinstance(semester, SemesterOutcome):
        outcome = semester
    else:
        outcome = outcome_of(semester)
    check_same_setup(outcome.program, site_id, instrument_id, outcome.source)
    planned = set(outcome.completion["target"].astype(str))
    ours = {str(n) for n in target_names}
    if planned != ours:
        odd = sorted(planned ^ ours)
        raise InputError(f"the semester plan is of other targets ({len(odd)} differ, e.g. "
                         f"{', '.join(odd[:3])})", file=outcome.source or None,
                         field="--semester-plan")
    return outcome


def program_verdict(outcome, start: str, end: str, budget_ms: float) -> dict:
    """The program figures of a SemesterOutcome (or "not assessed" for None), for a
    feasibility run over nights ``start``..``end`` (ISO dates) at ``budget_ms`` (m/s): a plan
    made for other nights or another budget says so in its reason."""
    if outcome is None:
        return {"program_verdict": "not assessed", "program_reason": NOT_ASSESSED}
    figures = outcome.figures()
    p = outcome.program
    differ = []
    if (p.get("start"), p.get("end")) != (start, end):
        differ.append(f"nights {p.get('start')}..{p.get('end')}")
    if p.get("budget_ms") is not None and abs(float(p["budget_ms"]) - budget_ms) > 1e-12:
        differ.append(f"budget {100 * float(p['budget_ms']):.1f} cm/s")
    if differ:
        figures["program_reason"] += (f" (the semester plan is for {', '.join(differ)}, not "
                                      f"this assessment's)")
    return figures
