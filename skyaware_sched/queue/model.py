"""Quantities every scheduler shares: allowed visit starts (candidates), the overhead between
consecutive visits, and the tie-break cost. Kept in one place so the CP-SAT model, the greedy
baseline and the hint agree exactly (the checker in :mod:`.check` recomputes them on its own).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .problem import QueueProblem


@dataclass
class Prepared:
    """allowed : bool (n, n_slots) visit may start there (windows, hard budget, grid edges).
    transition : int (n, n) slots that must separate the END of a visit of target i from the
        START of the next visit (of target j): fixed acquisition, or settle + the largest slew
        between i and j over the times either could be observed (conservative for an alt-az
        mount whose slews change through the night).
    lead : int, slots before the first visit of the night (acquisition or settle).
    lead_in : int (n,), the least overhead that can precede a visit of target i when it is not
        the night's first: min over possible predecessors j of transition[j, i] (j = i
        included: a later visit may follow an earlier one of the same target).
    lead_first : int (n,), the same for a target's FIRST visit (j = i excluded). ``[s - lead_in, s + length)`` intervals of consecutive visits
        never overlap, so they give a valid and tighter NoOverlap / LP relaxation (interval
        starts may be negative: the first visit only needs ``lead``).
    visit_slots, spacing_slots : int (n,).
    tie : float (n, n_slots) in [0, 1], the tie-break cost of a visit starting there.
    penalty : float (n, n_slots) >= 0, soft-budget cost in priority units (0 if hard).
    accumulated : float (n, n_slots) sum of the visit's exposures' contamination (m/s).
    """

    allowed: np.ndarray
    transition: np.ndarray
    lead: int
    lead_in: np.ndarray
    lead_first: np.ndarray
    visit_slots: np.ndarray
    spacing_slots: np.ndarray
    tie: np.ndarray
    penalty: np.ndarray
    accumulated: np.ndarray


def slew_transition_slots(problem: QueueProblem) -> np.ndarray:
    """(n, n) settle + worst-case slew in slots, for the sequence-dependent overhead model.

    For targets i, j the slew is evaluated at every slot where i could be ending a visit or j
    could be starting one (observable, dilated by one exposure), and the maximum is kept."""
    ov = problem.overheads
    alt, az = problem.altaz()
    n, m = problem.observable.shape
    masks = problem.observable.copy()
    for t in range(n):
        e = int(problem.exposure_slots[t])
        idx = np.flatnonzero(problem.observable[t])
        for d in range(1, e + 1):
            masks[t, np.minimum(idx + d, m - 1)] = True
    out = np.zeros((n, n), dtype=int)
    for i in range(n):
        slew = ov.slew_s(alt[i][None, :], az[i][None, :], alt, az)  # (n, m)
        use = masks | masks[i][None, :]
        worst = np.where(use, slew, 0.0).max(axis=1) if m else np.zeros(n)
        out[i] = problem.slots(ov.settle_s + worst)
    return out


def tie_cost(problem: QueueProblem) -> np.ndarray:
    """Tie-break cost (n, n_slots) in [0, 1] of a visit starting in the slot: half the mean over
    its exposures of contamination / per-exposure budget (capped at 1), half (airmass - 1)
    capped at 1 (airmass NaN counts as 1). Lower is better. Used only to break ties between
    schedules of equal priority sum."""
    n, m = problem.observable.shape
    cost = np.zeros((n, m))
    if problem.contamination_ms is not None:
        limit = problem.budget.per_exposure_ms or 0.10
        vc = problem.visit_contamination()
        rel = np.minimum(np.where(np.isfinite(vc), vc / limit, 1.0), 1.0)
        k = problem.exposures_per_visit
        mask = np.arange(vc.shape[2])[None, :] < k[:, None]
        cost += 0.5 * (rel * mask[:, None, :]).sum(axis=2) / k[:, None]
    if problem.airmass is not None:
        x = np.where(np.isfinite(problem.airmass), problem.airmass - 1.0, 1.0)
        cost += 0.5 * np.clip(x, 0.0, 1.0)
    return cost


def prepare(problem: QueueProblem) -> Prepared:
    n, m = problem.observable.shape
    lead = problem.lead_slots
    if problem.overheads.sequence_dependent and n:
        transition = slew_transition_slots(problem)
    else:
        transition = np.full((n, n), lead, dtype=int)
    allowed = problem.visit_start_ok(budget=True)
    vc = problem.visit_contamination() if n else np.zeros((0, m, 1))
    k = problem.exposures_per_visit
    mask = (np.arange(vc.shape[2])[None, :] < k[:, None])[:, None, :]
    penalty = np.zeros((n, m))
    b = problem.budget
    if problem.contamination_ms is not None and b.per_exposure_ms is not None and b.soft_weight:
        excess = np.where(mask, np.maximum(vc - b.per_exposure_ms, 0.0), 0.0)
        excess = np.where(np.isfinite(excess), excess, 1e3 * b.per_exposure_ms)
        penalty = b.soft_weight * excess.sum(axis=2) / b.per_exposure_ms
    accumulated = np.where(mask, np.where(np.isfinite(vc), vc, 1e9), 0.0).sum(axis=2)
    if problem.contamination_ms is None:
        accumulated = np.zeros((n, m))
    if n:
        incoming = transition.astype(float)
        with_self = incoming.min(axis=0)
        np.fill_diagonal(incoming, np.inf)  # a target's first visit never follows itself
        others = incoming.min(axis=0)
        lead_first = np.maximum(np.where(np.isfinite(others), others, lead), lead).astype(int)
        lead_in = np.maximum(np.minimum(with_self, lead_first), lead).astype(int)
    else:
        lead_first = lead_in = np.zeros(0, dtype=int)
    return Prepared(allowed=allowed, transition=transition, lead=lead, lead_in=lead_in,
                    lead_first=lead_first,
                    visit_slots=problem.visit_slots, spacing_slots=problem.spacing_slots,
                    tie=tie_cost(problem), penalty=penalty, accumulated=accumulated)


def candidate_starts(allowed_row: np.ndarray, stride: int) -> np.ndarray:
    """Allowed starts thinned to every ``stride``-th slot, keeping the first and last slot of
    every contiguous window so short windows are never lost."""
    idx = np.flatnonzero(allowed_row)
    if stride <= 1 or idx.size == 0:
        return idx
    edges = np.flatnonzero(np.diff(idx) != 1)
    firsts = np.r_[idx[0], idx[edges + 1]]
    lasts = np.r_[idx[edges], idx[-1]]
    keep = idx[idx % stride == 0]
    return np.unique(np.r_[keep, firsts, lasts])
