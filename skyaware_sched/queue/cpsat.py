"""The CP-SAT queue optimiser (OR-Tools). The models are in :mod:`.compact` (default) and
:mod:`.timeindexed`; docs/queue.md writes them out and gives the measurements.

Phases of :func:`solve_cpsat`, all within one time limit (wall clock, or CP-SAT's own
deterministic work units for reproducible runs):

1. the science (priority sum).
   * Fixed overhead: the compact model is exact; CP-SAT maximises the science and proves it.
   * Sequence-dependent slews: (a) the BOUND, the relaxation in which every visit only needs
     the least gap into and out of its target (model.Prepared.lead_in / lead_out); CP-SAT
     proves its optimum in seconds and that optimum bounds every valid schedule. If the
     relaxation's schedule also keeps every real slew it is optimal and we are done.
     (b) the SEARCH, a kernel search on the exact model (time-local slews between every pair
     of visits, :class:`.compact.CompactModel`): the first kernel is the targets of the
     relaxation's schedule, hinted with that schedule (CP-SAT repairs its broken slews);
     each next kernel adds the unused targets of highest priority per slot and is hinted with
     the best valid schedule so far; every round
     carries ``science <= bound``, so reaching the bound proves the optimum and stops.
2. the tie-break: keep that science, minimise the tie-break cost (lower contamination, lower
   airmass). It stops when proven or after ``tie_break_share`` of the time limit.

The reported ``objective``, ``bound`` and ``gap`` are phase 1's, on the integer priority sum.
"""
from __future__ import annotations

import time

import numpy as np
from ortools.sat.python import cp_model

from .compact import CompactModel
from .greedy import greedy_visits, shift_to_cheapest
from .model import Prepared, candidate_starts, gap_violations, prepare
from .params import PRIORITY_SCALE, SUBSOLVERS, TIE_SCALE
from .problem import QueueProblem
from .result import QueueResult, SolverReport, build_result
from .timeindexed import solve_time_indexed


class _Clock:
    """One time limit shared by the phases: wall seconds and/or CP-SAT deterministic units."""

    def __init__(self, time_limit_s, deterministic_time):
        self.t0 = time.perf_counter()
        self.limit_s, self.det = time_limit_s, deterministic_time
        self.work = 0.0

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def until(self, fraction: float, cap: float | None = None):
        """(wall s, det units) left until ``fraction`` of the limit has gone; ``cap`` (a
        fraction of the limit) caps the slice. With a deterministic limit the phases share
        out the work units alone: the wall-clock limit is then a safety net for the whole
        solve (whatever is left of it), never a phase's share, or a loaded machine would cut a
        phase at a load-dependent point without the net having run out."""
        wall = det = None
        if self.limit_s is not None and self.det is not None:
            wall = max(self.limit_s - self.elapsed(), 0.05)
        elif self.limit_s is not None:
            wall = max(fraction * self.limit_s - self.elapsed(), 0.05)
            if cap is not None:
                wall = min(wall, cap * self.limit_s)
        if self.det is not None:
            det = max(fraction * self.det - self.work, 0.01)
            if cap is not None:
                det = min(det, cap * self.det)
        return wall, det

    def left(self, fraction: float) -> bool:
        wall, det = self.until(fraction)
        return (wall is None or wall > 0.1) and (det is None or det > 0.02)

    def charge(self, solver):
        self.work += float(solver.deterministic_time)


def solve_cpsat(problem: QueueProblem, *, time_limit_s: float | None = 30.0,
                num_workers: int = 2, seed: int = 0,
                deterministic_time: float | None = None, stride: int = 1,
                cliques: bool = True, hint: bool = True, log: bool = False,
                formulation: str = "compact", tie_break_share: float = 0.2,
                bound_share: float = 0.3, kernel_rounds: int = 1,
                subsolvers: tuple | None = SUBSOLVERS) -> QueueResult:
    """Optimise the night with CP-SAT (see the module docstring).

    time_limit_s : wall-clock limit (s) for everything, ``None`` for none.
    num_workers, seed : CP-SAT ``num_workers`` and ``random_seed``.
    deterministic_time : if given, the limit in CP-SAT's deterministic work units (independent
        of machine load; with several workers ``interleave_search``): the same problem, seed,
        worker count and limit then give the same result. Leave ``time_limit_s=None``.
    stride : keep every stride-th candidate start (window edges kept). The bound reported is
        then that of the thinned model; :func:`skyaware_sched.queue.lp_bound` bounds the full.
    hint : warm starts (AddHint) from the greedy schedule, and with slews from the relaxation.
    formulation : "compact" (default) or "time-indexed" (fixed overheads; comparison only).
    cliques : time-indexed only: add the redundant interval-clique cuts.
    tie_break_share : the most of the time limit phase 2 (the tie-break) may take.
    bound_share : slews: the most of the time limit the relaxation (the bound) may take.
    kernel_rounds : slews: the kernel search's planned rounds (each an equal share of the
        search time left; a round that ends early, proven on its kernel, leaves its time to
        more rounds).
    subsolvers : CP-SAT full-problem subsolvers for phase 1 (:data:`.params.SUBSOLVERS`);
        ``None`` = CP-SAT's own default portfolio (always used for phase 2).
    """
    clock = _Clock(time_limit_s, deterministic_time)
    prep = prepare(problem)
    if formulation == "time-indexed":
        return solve_time_indexed(problem, prep, time_limit_s=time_limit_s,
                                  num_workers=num_workers, seed=seed,
                                  deterministic_time=deterministic_time, stride=stride,
                                  cliques=cliques, hint=hint, log=log)
    if formulation != "compact":
        raise ValueError(f"unknown formulation {formulation!r}")
    cands = [candidate_starts(prep.allowed[t], stride) for t in range(problem.n_targets)]
    greedy = greedy_visits(problem, prep, stride=stride) if hint else []
    run = dict(num_workers=num_workers, seed=seed, log=log)
    details = {"formulation": "compact", "num_workers": int(num_workers), "seed": int(seed),
               "time_limit_s": time_limit_s, "deterministic_time": deterministic_time,
               "stride": int(stride), "tie_break_share": tie_break_share,
               "greedy_hint_priority_sum": _priority_sum(problem, greedy),
               "build_s": clock.elapsed()}
    science_end = 1.0 - tie_break_share
    if problem.overheads.sequence_dependent:
        visits, objective, bound, status, final, phase = _science_with_slews(
            problem, prep, cands, greedy, clock, run, details, science_end=science_end,
            bound_share=bound_share, kernel_rounds=kernel_rounds, subsolvers=subsolvers,
            hint=hint)
    else:
        final = CompactModel(problem, prep, cands)
        final.maximise_science()
        if hint:
            final.hint(greedy)
        wall, det = clock.until(science_end)
        solver, code, visits = final.solve(time_limit_s=wall, deterministic_time=det,
                                           subsolvers=subsolvers, **run)
        clock.charge(solver)
        status = solver.status_name(code)
        objective, bound = _objective_and_bound(solver, visits)
        phase = {"phase1_s": clock.elapsed()}
        details.update(visit_nodes=len(final.keys), slew_pairs=0,
                       candidates=int(sum(final.useful[t].size for t, _ in final.keys)))
    details.update(phase)
    details["phase1_s"] = phase["phase1_s"]
    if visits is None:
        visits, objective, bound = list(greedy), float("nan"), float("nan")
        if status == "UNKNOWN":
            status = "UNKNOWN (greedy schedule returned)"
    else:
        visits = _tie_break(problem, prep, final, visits, objective, clock, run, details,
                            stride=stride, share=tie_break_share)
    details["deterministic_work"] = clock.work
    details["phase2_s"] = clock.elapsed() - details["phase1_s"]
    soft = bool(problem.budget.soft_weight)
    science_bound = bound / PRIORITY_SCALE if np.isfinite(bound) and not soft else float("nan")
    gap = abs(bound - objective) / max(abs(bound), 1.0) if np.isfinite(bound) else float("nan")
    report = SolverReport(method="cp-sat", status=status, objective=objective, bound=bound,
                          gap=gap, science_bound=float(science_bound), wall_s=clock.elapsed(),
                          solve_s=clock.elapsed() - details["build_s"], details=details)
    result = build_result(problem, visits, report)
    if np.isfinite(science_bound) and science_bound > 0:
        report.details["science_gap"] = float((science_bound - report.science) / science_bound)
    return result


def _science_with_slews(problem, prep, cands, greedy, clock, run, details, *, science_end,
                        bound_share, kernel_rounds, subsolvers, hint):
    """Phase 1 with sequence-dependent slews: the relaxation's bound, then the kernel search
    on the exact model. Returns (visits, objective, bound, status, final model, phase times)."""
    relax = CompactModel(problem, prep, cands, slews=False)
    relax.maximise_science()
    if hint:
        relax.hint(greedy)
    wall, det = clock.until(min(bound_share, science_end))
    solver, code, relaxed = relax.solve(time_limit_s=wall, deterministic_time=det,
                                        subsolvers=subsolvers, light_presolve=False, **run)
    clock.charge(solver)
    bound = float(solver.best_objective_bound) if relaxed is not None else float("nan")
    phase = {"bound_s": clock.elapsed(), "bound_status": solver.status_name(code),
             "relaxation_priority_sum": _priority_sum(problem, relaxed or [])}
    if relaxed is None:
        phase["phase1_s"] = clock.elapsed()
        return None, float("nan"), bound, solver.status_name(code), relax, phase
    best = max((_repaired(problem, prep, relaxed), list(greedy)),
               key=lambda v: _science(problem, prep, v))
    proven = code == cp_model.OPTIMAL and not gap_violations(prep, relaxed)
    rounds = []
    final = None
    kernel = {t for t, _ in relaxed}
    if proven:  # the relaxation's optimum keeps every real slew: it is the optimum
        best = relaxed
    order = _kernel_order(problem, prep, kernel)
    bucket = int(np.clip(len(order) // 8, 10, 25))  # a kernel grows by 10-25 targets a round
    hint_visits = relaxed  # round 0 repairs the relaxation's schedule; later rounds the best
    r = 0
    while not proven and clock.left(science_end):
        covers_all = not order
        final = CompactModel(problem, prep, cands, targets=kernel)
        final.maximise_science(at_most=int(np.floor(bound + 1e-9)))
        final.hint(hint_visits)
        wall, det = clock.until(science_end)
        share = 1.0 / max(kernel_rounds - r, 1)  # a round that ends early leaves its time
        wall = None if wall is None else wall * share
        det = None if det is None else det * share
        solver, code, found = final.solve(time_limit_s=wall, deterministic_time=det,
                                          subsolvers=subsolvers, **run)
        clock.charge(solver)
        if found is not None and _science(problem, prep, found) > _science(problem, prep, best):
            best = found
        value = _science(problem, prep, best)
        if covers_all and code in (cp_model.OPTIMAL, cp_model.FEASIBLE):
            bound = min(bound, float(solver.best_objective_bound))  # the exact model, all targets
        rounds.append({"targets": len(final.useful), "slew_pairs": len(final.pairs),
                       "status": solver.status_name(code), "priority_sum": value / PRIORITY_SCALE,
                       "at_s": round(clock.elapsed(), 3)})
        proven = value >= np.floor(bound + 1e-9)
        if covers_all:
            break
        hint_visits = best
        kernel |= set(order[:bucket])
        order = order[bucket:]
        r += 1
    if final is None:  # no search round ran: the last model is the relaxation's
        final = CompactModel(problem, prep, cands, targets={t for t, _ in best})
    objective = float(_science(problem, prep, best))
    phase.update(phase1_s=clock.elapsed(), kernel_rounds=rounds,
                 visit_nodes=len(final.keys), slew_pairs=len(final.pairs),
                 candidates=int(sum(final.useful[t].size for t, _ in final.keys)))
    status = "OPTIMAL" if objective >= np.floor(bound + 1e-9) else "FEASIBLE"
    return best, objective, float(np.floor(bound + 1e-9)), status, final, phase


def _kernel_order(problem, prep, kernel):
    """Targets outside the kernel with allowed starts, best priority per slot first."""
    rest = [t for t in np.flatnonzero(prep.allowed.any(axis=1)) if t not in kernel]
    density = problem.priority / (prep.visit_slots + prep.lead_in)
    return sorted(rest, key=lambda t: (-density[t], t))


def _repaired(problem, prep, visits):
    """The relaxation's schedule made valid: while two consecutive visits are closer than their
    real gap, drop the one of lower priority (removing a visit only widens the gaps)."""
    visits = sorted(visits, key=lambda v: v[1])
    while True:
        bad = gap_violations(prep, visits)
        if not bad:
            return visits
        k = max(bad[0], 0)
        if bad[0] < 0:
            drop = 0
        else:  # the lower-priority visit of the pair goes
            keep_first = problem.priority[visits[k][0]] > problem.priority[visits[k + 1][0]]
            drop = k + 1 if keep_first else k
        visits.pop(drop)


def _tie_break(problem, prep, model, visits, objective, clock, run, details, *, stride, share):
    """Phase 2: slide each visit to its cheapest start between its neighbours, then let CP-SAT
    minimise the tie-break cost at the same science, for at most ``share`` of the limit (it
    stops earlier when proven)."""
    t_start = clock.elapsed()
    visits = shift_to_cheapest(problem, prep, visits, stride=stride)
    cost = _tie_total(prep, visits)
    status = "not run"
    if model.keys and share > 0:
        model.hint(visits)
        model.minimise_tie_break(int(round(objective)))
        wall, det = clock.until(1.0, cap=share)
        solver, code, found = model.solve(time_limit_s=wall, deterministic_time=det,
                                          subsolvers=None, light_presolve=True, **run)
        clock.charge(solver)
        status = solver.status_name(code)
        if found is not None and _tie_total(prep, found) <= cost and not gap_violations(
                prep, found):
            visits, cost = found, _tie_total(prep, found)
    details.update(tie_break_cost=cost, tie_break_status=status,
                   tie_break_s=clock.elapsed() - t_start)
    return visits


def _objective_and_bound(solver, visits):
    if visits is None:
        return float("nan"), float("nan")
    return float(solver.objective_value), float(solver.best_objective_bound)


def _priority_sum(problem, visits) -> float:
    return float(sum(problem.priority[t] for t, _ in visits))


def _science(problem: QueueProblem, prep: Prepared, visits) -> int:
    """The phase-1 objective of visits, in integer units (priority x 100 minus penalties)."""
    prio = np.maximum(np.rint(problem.priority * PRIORITY_SCALE), 1).astype(np.int64)
    pen = np.rint(prep.penalty * PRIORITY_SCALE).astype(np.int64)
    return int(sum(prio[t] - pen[t, s] for t, s in visits))


def _tie_total(prep, visits) -> float:
    """Sum of the (rounded) tie-break costs of the visits, in tie units (0..1 per visit)."""
    return float(sum(np.rint(prep.tie[t, s] * TIE_SCALE) for t, s in visits)) / TIE_SCALE
