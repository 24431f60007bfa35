"""The shared runner: the same results in order here, in processes and on Dask."""
import os

import distributed

from skyaware_sched.parallel import run_tasks


def scaled(task, factor, offset):
    return (task * factor + offset, os.getpid())


def test_same_results_in_order_everywhere():
    tasks = list(range(7))
    here = run_tasks(scaled, tasks, shared=(3, 1))
    assert [r for r, _ in here] == [3 * t + 1 for t in tasks]
    assert {p for _, p in here} == {os.getpid()}
    done = []
    procs = run_tasks(scaled, tasks, shared=(3, 1), workers=2,
                      progress=lambda k, n: done.append((k, n)))
    assert [r for r, _ in procs] == [r for r, _ in here]
    assert os.getpid() not in {p for _, p in procs}
    assert done == [(7, 7)]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        remote = run_tasks(scaled, tasks, shared=(3, 1), scheduler=cluster.scheduler_address)
    assert [r for r, _ in remote] == [r for r, _ in here]


def polar_motion_far_ahead(task):
    """A real library warning raised in a task: polar motion beyond the IERS tables."""
    from astropy.time import Time
    from astropy.utils import iers

    iers.earth_orientation_table.get().pm_xy(Time(f"{2045 + task}-01-01"))
    return task


def test_worker_warnings_come_back_once_as_notes(capfd):
    """A warning raised in worker processes reaches the parent's collect_warnings as one note
    (astropy's IERS warning, raised by every task), and the workers print nothing."""
    import skyaware_sched  # noqa: F401  (offline astropy: beyond the tables is a warning)
    from skyaware_sched.notes import collect_warnings, earth_orientation_note

    capfd.readouterr()
    for workers in (1, 2):
        with collect_warnings() as notes:
            out = run_tasks(polar_motion_far_ahead, range(4), workers=workers)
        assert out == [0, 1, 2, 3]
        assert notes == [earth_orientation_note()]
    captured = capfd.readouterr()
    assert "polar motion" not in captured.err + captured.out
