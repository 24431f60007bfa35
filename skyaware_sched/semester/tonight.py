"""Tonight's visits of a semester plan as the night's requests (``queue --semester-plan``).

The semester plan (``semester_plan.csv`` and ``program.json`` of a ``skyaware-sched
semester`` run) says which targets to visit on each night and how often; the night's queue
then places those visits with its own 1-minute slots, the night's measured conditions and
slews. :func:`tonight_requests` turns the plan's rows of one night into a TargetList: the
planned targets only, each asking for its planned number of visits.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..forecast import parse_night
from ..instruments import load_instrument
from ..outputs import read_csv
from ..sites import load_site
from ..targets import TargetList
from .outcome import check_same_setup

__all__ = ["tonight_requests"]


def tonight_requests(plan_dir, targets: TargetList, night, *, site=None,
                     instrument=None) -> tuple[TargetList, str]:
    """(targets, note): the targets of ``targets`` with visits planned on local date
    ``night`` in the semester plan in ``plan_dir``, ``visits`` set to the planned count.
    ``site`` and ``instrument`` (ids, TOML paths or objects; None: the instrument's site,
    neid-hr) must be the plan's. InputError when the directory is not a semester plan, was
    planned for another site or instrument, has no visits that night, or names a target the
    list does not have."""
    plan_dir = Path(plan_dir)
    path, program_path = plan_dir / "semester_plan.csv", plan_dir / "program.json"
    if not (path.is_file() and program_path.is_file()):
        raise InputError("not a semester plan (semester_plan.csv and program.json expected; "
                         "run skyaware-sched semester)", file=plan_dir,
                         field="--semester-plan")
    program = json.loads(program_path.read_text())
    inst = load_instrument(instrument)
    check_same_setup(program, load_site(site if site is not None else inst.site).id, inst.id,
                     plan_dir)
    rows = read_csv(path, dtype={"target": str, "night": str})
    date = parse_night(night).isoformat()
    tonight = rows[rows["night"] == date]
    if not len(tonight):
        raise InputError(f"the semester plan has no visits on the night of {date}",
                         file=path, field="--semester-plan")
    counts = tonight.groupby("target", sort=False).size()
    names = list(np.asarray(targets.names))
    index = []
    for name in counts.index:
        i = names.index(name) if name in names else targets.find(name)
        if i is None:
            raise InputError(f"planned target {name!r} is not in the target list",
                             file=path, field="target")
        index.append(int(i))
    sub = targets[np.array(index)]
    table = sub.table.copy()
    table["visits"] = counts.to_numpy(dtype=int)
    table["min_visits"] = np.minimum(table["min_visits"].to_numpy(dtype=int),
                                     table["visits"].to_numpy(dtype=int))
    note = (f"semester plan {plan_dir}: {len(counts)} targets with {int(counts.sum())} "
            f"visits planned on the night of {date} (the other targets left out)")
    return TargetList(table, sub.coords, sub.source, sub.notes), note
