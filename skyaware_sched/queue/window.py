"""Large-neighbourhood search on the exact model: windows of the night re-optimised in turn
(docs/queue.md, "The search").

One step frees every visit that starts in a window [lo, hi) of a valid schedule, keeps the
others fixed, and lets CP-SAT choose the window's visits afresh from every target that has an
allowed start there (the exact compact model, :class:`.compact.CompactModel`, on these
targets, with the last visit before and the first visit after the window as fixed
neighbours, so the slews into and out of the window are exact). A target's visits outside the
window count against its request and keep their spacing. The subproblem is small (a few
visits, tens of targets) and CP-SAT usually proves it in well under a second; the step keeps
its result only if it is worth more. Windows overlap by half and sweep the night again while
time is left and a sweep still improved.
"""
from __future__ import annotations

import numpy as np

from .compact import CompactModel
from .model import Prepared, gap_violations
from .params import PRIORITY_SCALE
from .problem import QueueProblem


def window_step(problem: QueueProblem, prep: Prepared, cands, visits, lo: int, hi: int, *,
                solve_kw: dict, max_targets: int = 40):
    """(visits, solver) after re-optimising the visits starting in [lo, hi) over at most
    ``max_targets`` targets (those of the window's visits first, then the most priority per
    slot); the input visits if nothing better was found (solver None: nothing to solve)."""
    visits = sorted(visits, key=lambda v: v[1])
    inside = [v for v in visits if lo <= v[1] < hi]
    outside = [v for v in visits if not lo <= v[1] < hi]
    before = [v for v in outside if v[1] < lo]
    after = [v for v in outside if v[1] >= hi]
    left = before[-1][1] + int(prep.visit_slots[before[-1][0]]) if before else 0
    right = after[0][1] if after else problem.n_slots
    count, free = {}, {}
    for t in range(problem.n_targets):
        others = [s for u, s in outside if u == t]
        room = int(problem.visits[t]) - len(others)
        c = cands[t]
        if room <= 0 or c.size == 0:
            continue
        c = c[(c >= max(lo, left)) & (c < hi) & (c + prep.visit_slots[t] <= right)]
        spacing = max(int(prep.spacing_slots[t]), 1)
        for s in others:
            c = c[np.abs(c - s) >= spacing]
        if problem.budget.per_target_total_ms is not None or c.size == 0:
            continue  # (the accumulated budget: windows leave such targets alone)
        count[t], free[t] = room, c
    inside_ok = all(t in free and s in free[t] for t, s in inside)
    if not free or not inside_ok:
        return visits, None
    if len(free) > max_targets:  # the inside targets, then the densest in priority per slot
        keep = {t for t, _ in inside}
        density = problem.priority / (prep.visit_slots + prep.lead_in)
        for t in sorted(free, key=lambda t: (-density[t], t)):
            if len(keep) >= max_targets:
                break
            keep.add(t)
        count = {t: count[t] for t in keep}
        free = {t: free[t] for t in keep}
    sub = list(cands)
    for t, c in free.items():
        sub[t] = c
    fixed = [v for v in (before[-1:] + after[:1])]
    model = CompactModel(problem, prep, sub, targets=set(free), visits=count, fixed=fixed)
    prio = np.maximum(np.rint(problem.priority * PRIORITY_SCALE), 1).astype(np.int64)
    pen = np.rint(prep.penalty * PRIORITY_SCALE).astype(np.int64)
    current = int(sum(prio[t] - pen[t, s] for t, s in inside))
    model.model.add(model.science >= current)
    model.maximise_science()
    model.hint(inside)
    solver, code, found = model.solve(**solve_kw)
    if found is None:
        return visits, solver
    new = sorted(outside + found, key=lambda v: v[1])
    value = int(sum(prio[t] - pen[t, s] for t, s in found))
    if value > current and not gap_violations(prep, new):
        return new, solver
    return visits, solver
