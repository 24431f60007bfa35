"""Why a target got no visit, and how much of the night a schedule uses (overheads counted).

From the problem's arrays alone (docs/queue.md, "Reasons"), in this order:

1. never observable for a whole visit (altitude, airmass, twilight or Moon limits:
   the caller, who knows which, can say more: :mod:`skyaware_sched.nightly`);
2. never under the budget at any time a whole visit is observable;
   then: fewer allowed starts, spaced as the visits must be, than its ``min_visits``;
3. a window it could use is free in the final schedule (its overhead included): "not
   placed before the time limit" when the solver stopped short of proving optimality,
   else the constraint that kept it out (spacing, slews, the accumulated budget);
4. night full: no gap anywhere in the night is long enough for its overhead and visit;
5. its windows are taken by other visits: "lost to higher priorities" when a visit of
   equal or higher priority sits in every one of them, else "its windows went to other
   visits (more priority in total)".

A visit occupies its exposures (readout included) and the overhead before it: the fixed
acquisition, or settle + slew from the previous visit (sequence-dependent slews, at the
slot positions the schedulers use).
"""
from __future__ import annotations

import numpy as np

from .problem import QueueProblem

__all__ = ["REASON_NEVER_UP", "REASON_OVER_BUDGET", "REASON_TOO_FEW", "REASON_LOST",
           "REASON_NOT_FOUND", "REASON_NIGHT_FULL", "REASON_CROWDED", "REASON_FREE_UNUSED",
           "occupancy", "unscheduled_reasons"]

REASON_NEVER_UP = "never observable for a whole visit (altitude, airmass, twilight or Moon)"
REASON_OVER_BUDGET = "never under budget at any time it is up"
REASON_TOO_FEW = ("fewer than its min_visits visits fit in the night (its windows under "
                  "budget, with the spacing between visits)")
REASON_LOST = "lost to higher priorities"
REASON_NOT_FOUND = "not placed before the time limit (solution not proven optimal)"
REASON_NIGHT_FULL = ("night full: no gap left long enough for its overhead and visit "
                     "(science and overheads fill the night)")
REASON_CROWDED = "its windows went to other visits (more priority in total)"
REASON_FREE_UNUSED = ("a window was free but not usable (visit spacing, slews or the "
                      "accumulated budget)")


def occupancy(problem: QueueProblem, visits) -> tuple[np.ndarray, np.ndarray, float]:
    """(occupied (n_slots,) bool, owner (n_slots,) target index or -1, overhead seconds)
    of the visits [(target, start slot)]: each visit's slots and the overhead before it;
    the overhead seconds count acquisitions (or settle + slews) and detector readouts."""
    m = problem.n_slots
    owner = np.full(m, -1)
    overhead_s = 0.0
    ov = problem.overheads
    previous = None
    for t, s in sorted(visits, key=lambda v: v[1]):
        t, s = int(t), int(s)
        need_s = _lead_s(problem, previous, t, s)
        lead = int(problem.slots(need_s))
        end = s + int(problem.visit_slots[t])
        owner[max(0, s - lead):min(m, end)] = t
        overhead_s += need_s + ov.readout_s * int(problem.exposures_per_visit[t])
        previous = (t, end)
    return owner >= 0, owner, overhead_s


def _lead_s(problem: QueueProblem, previous, t: int, s: int) -> float:
    """Overhead (s) before a visit of ``t`` at slot ``s`` after ``previous`` (target, end
    slot) or None."""
    ov = problem.overheads
    if not ov.sequence_dependent:
        return ov.acquisition_s
    if previous is None or previous[0] == t:
        return ov.settle_s
    alt, az = problem.altaz()
    t0, e0 = previous
    e0 = min(e0, problem.n_slots - 1)
    return ov.settle_s + float(ov.slew_s(alt[t0, e0], az[t0, e0], alt[t, s], az[t, s]))


def unscheduled_reasons(problem: QueueProblem, visits, status: str) -> list[str]:
    """The reason of every target ('' for a target with a visit), in the order of the
    module docstring; ``status`` is the solver's (OPTIMAL, FEASIBLE, ..., HEURISTIC)."""
    up = problem.visit_start_ok(budget=False).any(axis=1)
    allowed = problem.visit_start_ok(budget=True)
    occupied, owner, _ = occupancy(problem, visits)
    got = {int(t) for t, _ in visits}
    largest_gap = _largest_gap(occupied)
    lead = problem.lead_slots
    out = []
    for t in range(problem.n_targets):
        if t in got:
            out.append("")
        elif not up[t]:
            out.append(REASON_NEVER_UP)
        elif not allowed[t].any():
            out.append(REASON_OVER_BUDGET)
        elif _most_visits(problem, t, allowed[t]) < problem.min_visits[t]:
            out.append(REASON_TOO_FEW)
        else:
            out.append(_contested_reason(problem, t, allowed[t], occupied, owner, status,
                                         largest_gap, lead))
    return out


def _contested_reason(problem, t, allowed, occupied, owner, status, largest_gap,
                      lead) -> str:
    length = int(problem.visit_slots[t])
    need = lead + length
    starts = np.flatnonzero(allowed)
    lo, hi = np.maximum(0, starts - lead), starts + length  # each window [lo, hi)
    busy = np.r_[0, np.cumsum(occupied, dtype=np.int64)]
    if (busy[np.minimum(hi, occupied.size)] - busy[lo] == 0).any():
        return REASON_NOT_FOUND if status not in ("OPTIMAL", "HEURISTIC") \
            else REASON_FREE_UNUSED
    if largest_gap < need:
        return REASON_NIGHT_FULL
    # the highest priority among the visits owning a slot of each window
    owner_prio = np.where(owner >= 0, problem.priority[np.maximum(owner, 0)], -np.inf)
    padded = np.r_[owner_prio, np.full(need, -np.inf)]
    top = np.lib.stride_tricks.sliding_window_view(padded, need)[:, :need].max(axis=1)
    widths = hi - lo  # windows cut by the start of the night are shorter than need
    short = widths < need
    best = top[lo]
    if short.any():
        best[short] = [owner_prio[a:b].max(initial=-np.inf) for a, b in zip(lo[short],
                                                                           hi[short])]
    if (best >= problem.priority[t]).all():
        return REASON_LOST
    return REASON_CROWDED


def _most_visits(problem: QueueProblem, t: int, allowed: np.ndarray) -> int:
    """The most visits of t the allowed starts hold, each the spacing (and the visit with its
    settle) after the one before: taking the earliest start each time is optimal."""
    need = max(int(problem.spacing_slots[t]), int(problem.visit_slots[t]) + problem.lead_slots,
               1)
    count, last = 0, None
    for s in np.flatnonzero(allowed):
        if last is None or s >= last + need:
            count, last = count + 1, s
            if count >= problem.min_visits[t]:
                break
    return count


def _largest_gap(occupied: np.ndarray) -> int:
    """The longest run of free slots."""
    best = run = 0
    for busy in occupied:
        run = 0 if busy else run + 1
        best = max(best, run)
    return best
