"""CP-SAT settings shared by every model (the night's and the semester's): integer scales,
solver parameters and the interruptible solve."""
from __future__ import annotations

from ..interrupts import stop_on_signal

PRIORITY_SCALE = 100
TIE_SCALE = 100
CONTAMINATION_SCALE = 100000  # integer units of 10 micro-m/s for the accumulated budget

#: Full-problem subsolvers, in the order CP-SAT hands them to its workers (the first ones get
#: a worker when there are few). Measured on the 200-target benchmark (docs/queue.md): with
#: CP-SAT's default portfolio 2 workers stalled at a 12-14 % gap in 30 s, 16 workers proved
#: optimality in 9 s (the reduced-cost LP worker found the optimum, max_lp the bound); with
#: "reduced_costs" first, 2 workers prove it in about 2 s.
SUBSOLVERS = ("reduced_costs", "max_lp", "default_lp", "quick_restart")


def set_params(solver, *, time_limit_s, num_workers, seed, deterministic_time, log,
               light_presolve=False, subsolvers=SUBSOLVERS, gap_limit=0.0):
    """Set a CpSolver's parameters. ``deterministic_time`` (CP-SAT work units, independent of
    the machine's load) with ``interleave_search`` when several workers make a run
    reproducible; ``light_presolve`` switches presolve probing off (the slew models: probing
    alone took 10-13 s of a 30 s limit on 200 targets); ``gap_limit`` stops at that relative
    gap between objective and bound."""
    params = solver.parameters
    if subsolvers:
        params.subsolvers.extend(list(subsolvers))
    if light_presolve:
        params.cp_model_probing_level = 0
    params.num_workers = int(num_workers)
    params.random_seed = int(seed)
    params.log_search_progress = bool(log)
    params.catch_sigint_signal = False  # signals are ours (interrupts.stop_on_signal)
    if time_limit_s is not None:
        params.max_time_in_seconds = max(float(time_limit_s), 0.01)
    if deterministic_time is not None:
        params.max_deterministic_time = max(float(deterministic_time), 0.01)
        if num_workers > 1:
            params.interleave_search = True
    if gap_limit:
        params.relative_gap_limit = float(gap_limit)


def solve_interruptible(solver, model):
    """``solver.solve(model)`` that a SIGINT/SIGTERM stops at once (then raises
    :class:`~skyaware_sched.interrupts.Interrupted`); CP-SAT's own handler is off
    (:func:`set_params`)."""
    with stop_on_signal(solver.stop_search):
        return solver.solve(model)
