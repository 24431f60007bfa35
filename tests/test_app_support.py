"""Shared inputs of the app tests: ANALYTIC error tables (test data, never shipped) in a
directory the app reads through SKYAWARE_SCHED_TABLE_DIR, and small input files."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from test_tables import T0, analytic_bias, analytic_floor, analytic_var, dv_axis

APP = Path(__file__).resolve().parents[1] / "app" / "streamlit_app.py"
#: a corrected table's bias is this fraction of the uncorrected one (analytic test data)
CORRECTED_BIAS_FRACTION = 0.1


def write_analytic_tables(directory: Path, instrument: str = "neid-hr") -> dict:
    """``<instrument>__<method>.npz`` for none, the sky-fibre corrections and the bundle.

    'none' is the peak-pulling law of test_tables.py; the corrections keep
    CORRECTED_BIAS_FRACTION of its bias and have twice its sky-photon and read-noise
    variances (a second fibre's spectrum is subtracted).
    """
    from skyaware_sched.tables.build import assemble_table
    from skyaware_sched.tables.format import write_table_file

    vmag, sky, dv = np.arange(0, 16.01, 1.0), np.arange(14, 24.01, 1.0), dv_axis()
    V, S, D = np.meshgrid(vmag, sky, dv, indexing="ij")
    vs, vr = analytic_var(V, S, D)
    paths = {}
    for method, fb, fv in (("none", 1.0, 1.0), ("ccf_subtraction", CORRECTED_BIAS_FRACTION, 2.0),
                           ("model_subtraction", CORRECTED_BIAS_FRACTION, 2.0),
                           ("broadband", CORRECTED_BIAS_FRACTION, 2.0)):
        arrays, meta = assemble_table(
            instrument=instrument, method=method, vmag=vmag, sky_sb=sky, dv_kms=dv,
            bias_ms=fb * analytic_bias(V, S, D),
            variances_ms2={"var_sky_photon_ms2": fv * vs, "var_read_ms2": fv * vr},
            floor_ms=analytic_floor(vmag), exptime_s=T0,
            simulator={"note": "analytic peak-pulling law, TEST DATA"}, engine="analytic-test",
            seed=0, realizations=0, source="analytic-test")
        paths[method] = directory / f"{instrument}__{method}.npz"
        write_table_file(paths[method], arrays, meta)
    return paths


def demo_csv_text(n: int | None = None) -> str:
    """The bundled demo list's CSV (optionally its first n data rows)."""
    from importlib import resources

    text = resources.files("skyaware_sched.data").joinpath("demo_targets.csv").read_text()
    if n is None:
        return text
    lines = text.splitlines()
    comments = [ln for ln in lines if ln.lstrip().startswith("#")]
    body = [ln for ln in lines if not ln.lstrip().startswith("#")]
    return "\n".join(comments + body[: n + 1]) + "\n"
