"""What the contamination forecast wins against a conventional rule, on the same night.

The conventional baseline is the SAME optimiser on the SAME problem (targets, slots, requests,
overheads) with one change: its visits may start wherever a rule allows (e.g. the usual 30 deg
from the Moon, :func:`skyaware_sched.nightly.moon_rule_observable`) instead of where the
forecast keeps every exposure under the budget; it does not see the contamination at all. Its
schedule is then scored on the forecast's problem, so its exposures over the budget are counted
with the forecast's predictions. Physics-free: the rule arrives as a boolean array.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .problem import Budget, QueueProblem
from .result import QueueResult, build_result


def rule_problem(problem: QueueProblem, observable: np.ndarray) -> QueueProblem:
    """The night of ``problem`` as a rule-based scheduler sees it: exposures may start where
    ``observable`` (n_targets, n_slots) says, no contamination prediction, no budget. The
    problem's other arrays are shared, not copied."""
    return dataclasses.replace(problem, observable=np.asarray(observable, dtype=bool),
                               contamination_ms=None, budget=Budget(per_exposure_ms=None))


def rescored(problem: QueueProblem, rule_result: QueueResult) -> QueueResult:
    """The rule's schedule on the forecast's problem: the same visits, their exposures with the
    predicted contamination and ``over_budget`` flags, the metrics (exposures over budget
    included) of the forecast; the rule's solver report is kept."""
    report = dataclasses.replace(rule_result.solver, details=dict(rule_result.solver.details))
    return build_result(problem, rule_result.visits, report)


def wins(ours: QueueResult, rule: QueueResult, rule_observable: np.ndarray | None = None) -> dict:
    """What ours gains over the rule's schedule (scored on the same forecast, see
    :func:`rescored`): exposures and science hours gained, priority gained, and the rule's
    exposures over the budget (which ours never has with a hard budget); with the rule's
    ``rule_observable``, also how many of ours start where the rule forbids (the time it
    throws away that the forecast uses)."""
    a, b = ours.metrics, rule.metrics
    forbidden = 0
    if rule_observable is not None and len(ours.exposures):
        rows = {name: i for i, name in enumerate(ours.problem.names)}
        t = ours.exposures["target"].map(rows).to_numpy(dtype=int)
        s = ours.exposures["slot"].to_numpy(dtype=int)
        forbidden = int((~np.asarray(rule_observable, dtype=bool)[t, s]).sum())
    return {"exposures_gained": int(a["exposures"] - b["exposures"]),
            "science_h_gained": float(a["science_h"] - b["science_h"]),
            "priority_gained": float(a["priority_sum"] - b["priority_sum"]),
            "rule_over_budget_exposures": int(b["over_budget_exposures"]),
            "rule_exposures": int(b["exposures"]), "rule_science_h": float(b["science_h"]),
            "exposures": int(a["exposures"]), "science_h": float(a["science_h"]),
            "over_budget_exposures": int(a["over_budget_exposures"]),
            "exposures_the_rule_forbids": forbidden}
