"""The compiled lookup kernel (skyaware_sched/tables/kernel.py): its log2 / exp2 against
numpy in float64 (the independent reference), and numba's on-disk cache: processes that
compile at once into one cache, a process that loads it, and a process with no writable
cache directory at all (a read-only install), each giving the same lookups.

The lookup's interpolation itself is checked in tests/test_tables.py (scipy's
RegularGridInterpolator and analytic tables).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
from numba import njit

from skyaware_sched.tables import load_table
from skyaware_sched.tables.kernel import exp2f, log2f


@njit
def _log2_all(x, out):
    for i in range(x.size):
        out[i] = log2f(x[i])


@njit
def _exp2_all(x, out):
    for i in range(x.size):
        out[i] = exp2f(x[i])


def test_log2f_within_1p5_ulp_and_ieee_special_values():
    rng = np.random.default_rng(11)
    x = np.concatenate([rng.uniform(1e-6, 10, 200_000), 10 ** rng.uniform(-37, 38, 200_000),
                        [2.0 ** -149, 1e-40, 1.0, 2.0, 0.5]]).astype(np.float32)
    out = np.empty_like(x)
    _log2_all(x, out)
    ref = np.log2(x.astype(np.float64))
    ulp = np.spacing(np.abs(ref).astype(np.float32)).astype(np.float64)
    assert np.max(np.abs(out - ref) / ulp) < 1.5
    special = np.array([0.0, -1.0, np.nan, np.inf, -np.inf], dtype=np.float32)
    got = np.empty_like(special)
    _log2_all(special, got)
    assert got[0] == -np.inf and np.isnan(got[1]) and np.isnan(got[2])
    assert got[3] == np.inf and np.isnan(got[4])


def test_exp2f_within_2e7_and_overflow_underflow():
    rng = np.random.default_rng(12)
    x = rng.uniform(-125, 127, 400_000).astype(np.float32)
    out = np.empty_like(x)
    _exp2_all(x, out)
    ref = np.exp2(x.astype(np.float64))
    assert np.max(np.abs(out / ref - 1)) < 2e-7
    edge = np.array([np.nan, np.inf, -np.inf, 128.0, 200.0, -149.0, -151.0, -300.0, 0.0],
                    dtype=np.float32)
    got = np.empty_like(edge)
    _exp2_all(edge, got)
    assert np.isnan(got[0]) and got[1] == np.inf and got[2] == 0.0
    assert got[3] == np.inf and got[4] == np.inf
    assert got[5] == np.float32(2.0 ** -149)          # the smallest subnormal
    assert got[6] == 0.0 and got[7] == 0.0 and got[8] == 1.0


_PROBE = """
import json, sys
from skyaware_sched.tables import load_table, kernel
r = load_table('neid-hr', 'none').lookup([6.0, 10.0, 13.0], [18.0, 20.0, 22.5], [4.0, -2.6, 30.0])
print(json.dumps({"total": r.total_ms.tolist(), "floor": r.floor_ms.tolist(),
                  "hits": len(kernel.interpolate.stats.cache_hits)}))
"""


def _probe_env(cache_dir):
    """Environment of a fresh interpreter whose numba cache can only be ``cache_dir``."""
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(cache_dir)
    env["NUMBA_CACHE_LOCATOR_CLASSES"] = "UserProvidedCacheLocator"
    return env


def _run(procs):
    outs = []
    for proc in procs:
        stdout, stderr = proc.communicate(timeout=300)
        assert proc.returncode == 0, stderr
        outs.append(json.loads(stdout.strip().splitlines()[-1]))
    return outs


def _start(env):
    return subprocess.Popen([sys.executable, "-c", _PROBE], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_cache_concurrent_writers_loader_and_no_cache_directory(tmp_path):
    """Two processes compile into one empty cache at once (pytest -n 2 on a fresh clone),
    beside them one with no writable cache directory (a read-only install; here the only
    allowed directory would lie under a file, so numba refuses cache=True and the kernel
    compiles in the process); then a fourth loads the cache. All agree with this process."""
    cache = tmp_path / "numba-cache"
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    writers_and_uncached = _run([_start(_probe_env(cache)), _start(_probe_env(cache)),
                                 _start(_probe_env(blocker / "cache"))])
    assert writers_and_uncached[2]["hits"] == 0
    assert list(cache.rglob("*.nbi")), "the kernel was not written to the cache"
    (loaded,) = _run([_start(_probe_env(cache))])
    assert loaded["hits"] >= 1                       # read from the cache, not compiled
    here = load_table("neid-hr", "none").lookup([6.0, 10.0, 13.0], [18.0, 20.0, 22.5],
                                                [4.0, -2.6, 30.0])
    for out in writers_and_uncached + [loaded]:
        assert out["total"] == here.total_ms.tolist()
        assert out["floor"] == here.floor_ms.tolist()
