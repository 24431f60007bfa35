"""Generating error tables: from simulated physical arrays to the stored, normalised form.

:func:`assemble_table` turns physical arrays on a (V, sky, dv) grid (signed bias, variance
components of sigma, floor) into the arrays and metadata that :mod:`.format` writes and
:class:`~skyaware_sched.tables.lookup.ErrorTable` reads (see the lookup module for the
normalisation by flux laws).
"""
from __future__ import annotations

import numpy as np

from .. import __version__
from ..errors import InputError
from .format import FLOOR_ARRAY, KIND, SCHEMA_VERSION

#: Flux and exposure-time laws of the stored fields (interfaces.md "Simulator grid API"):
#: physical = stored * F_star**star_flux_power * F_sky**sky_flux_power * (t/t0)**exptime_power,
#: with F = 10**(-0.4 mag).
FIELD_LAWS = {
    "bias_ms": dict(name="bias_norm", unit="m/s", star_flux_power=-1.0, sky_flux_power=1.0,
                    exptime_power=0.0,
                    doc="signed bias / (F_sky/F_star): linear in the flux ratio (FACTS 2)"),
    "var_sky_photon_ms2": dict(name="var_sky_photon_norm", unit="(m/s)^2",
                               star_flux_power=-2.0, sky_flux_power=1.0, exptime_power=-1.0,
                               doc="sky photon noise (science + sky fibre): F_sky/F_star^2/t"),
    "var_read_ms2": dict(name="var_read_norm", unit="(m/s)^2", star_flux_power=-2.0,
                         sky_flux_power=0.0, exptime_power=-2.0,
                         doc="read noise a correction adds: 1/F_star^2/t^2"),
    "var_star_ms2": dict(name="var_star_norm", unit="(m/s)^2", star_flux_power=-1.0,
                         sky_flux_power=0.0, exptime_power=-1.0,
                         doc="star photons a correction mixes in: 1/F_star/t"),
}


def _flux(mag):
    return 10.0 ** (-0.4 * np.asarray(mag, dtype=np.float64))


def fit_floor_model(vmag: np.ndarray, floor_ms: np.ndarray) -> dict:
    """Fit floor^2 = a / F_star + b / F_star^2 (star photons, read noise) by relative NNLS."""
    from scipy.optimize import nnls

    x = 1.0 / _flux(vmag)
    y = np.asarray(floor_ms, dtype=np.float64) ** 2
    ok = np.isfinite(y) & (y > 0)
    if ok.sum() < 2:
        return {"star_var_coeff": 0.0, "read_var_coeff": 0.0, "max_rel_dev": None}
    A = np.stack([x[ok], x[ok] ** 2], axis=1) / y[ok, None]
    coef, _ = nnls(A, np.ones(ok.sum()))
    model = np.sqrt(coef[0] * x + coef[1] * x ** 2)
    dev = float(np.max(np.abs(model[ok] / np.sqrt(y[ok]) - 1.0)))
    return {"star_var_coeff": float(coef[0]), "read_var_coeff": float(coef[1]),
            "max_rel_dev": dev,
            "doc": "floor_ms^2 ~ star_var_coeff/F_star + read_var_coeff/F_star^2 at exptime_s"}


def assemble_table(*, instrument: str, method: str, vmag, sky_sb, dv_kms, bias_ms,
                   variances_ms2: dict, floor_ms, exptime_s: float, simulator: dict,
                   engine: str, seed: int, realizations: int, source: str,
                   sigma_ms=None, extra_metadata: dict | None = None):
    """Stored arrays and metadata from physical arrays shaped (n_vmag, n_sky, n_dv).

    ``variances_ms2`` maps ``var_sky_photon_ms2`` / ``var_read_ms2`` / ``var_star_ms2`` to
    arrays (components that are zero everywhere are dropped). ``floor_ms`` is (n_vmag,) or
    the full grid (then it must not depend on sky or dv). ``sigma_ms``, when given, is checked
    against the quadrature sum of the components. ``source`` says where the numbers come
    from (``simulate_grid`` for shipped tables; anything else is test data).
    """
    vmag = np.asarray(vmag, dtype=np.float64)
    sky_sb = np.asarray(sky_sb, dtype=np.float64)
    dv_kms = np.asarray(dv_kms, dtype=np.float64)
    shape = (vmag.size, sky_sb.size, dv_kms.size)
    bias = np.asarray(bias_ms, dtype=np.float64)
    if bias.shape != shape:
        raise InputError(f"bias_ms has shape {bias.shape}, expected {shape}", field="bias_ms")
    V = vmag[:, None, None]
    S = sky_sb[None, :, None]
    arrays = {"vmag": vmag, "sky_sb": sky_sb, "dv_kms": dv_kms}
    fields = []
    total_var = np.zeros(shape)
    for key in ("bias_ms", "var_sky_photon_ms2", "var_read_ms2", "var_star_ms2"):
        value = bias if key == "bias_ms" else variances_ms2.get(key)
        if value is None:
            continue
        value = np.broadcast_to(np.asarray(value, dtype=np.float64), shape)
        if not np.all(np.isfinite(value)):
            raise InputError(f"{key} has non-finite values", field=key)
        if key != "bias_ms":
            if np.any(value < 0):
                raise InputError(f"{key} has negative variances", field=key)
            total_var = total_var + value
            if not np.any(value > 0):
                continue
        law = FIELD_LAWS[key]
        norm = value / (_flux(V) ** law["star_flux_power"] * _flux(S) ** law["sky_flux_power"])
        arrays[law["name"]] = norm.astype(np.float32)
        fields.append({"quantity": key, **law})
    if sigma_ms is not None:
        sig = np.asarray(sigma_ms, dtype=np.float64)
        dev = np.abs(np.sqrt(total_var) - sig)
        if np.any(dev > 1e-3 * np.maximum(sig, 1e-12) + 1e-9):
            raise InputError("variance components do not add up to sigma_ms^2", field="sigma_ms")
    floor = np.asarray(floor_ms, dtype=np.float64)
    if floor.ndim == 3:
        spread = np.nanmax(floor, axis=(1, 2)) - np.nanmin(floor, axis=(1, 2))
        if np.any(spread > 1e-6 * np.nanmax(floor, axis=(1, 2))):
            raise InputError("floor_ms depends on sky or dv; it must be the star's own noise",
                             field="floor_ms")
        floor = floor[:, 0, 0]
    if floor.shape != (vmag.size,):
        raise InputError(f"floor_ms has shape {floor.shape}", field="floor_ms")
    arrays[FLOOR_ARRAY] = floor.astype(np.float32)
    metadata = {
        "kind": KIND, "schema_version": SCHEMA_VERSION, "instrument": instrument,
        "method": method, "exptime_s": float(exptime_s), "fields": fields,
        "grid": {"vmag": vmag.tolist(), "sky_sb": sky_sb.tolist(), "dv_kms": dv_kms.tolist()},
        "floor_model": fit_floor_model(vmag, floor),
        "simulator": simulator, "engine": engine, "seed": int(seed),
        "realizations": int(realizations), "package_version": __version__, "source": source,
    }
    if extra_metadata:
        metadata.update(extra_metadata)
    return arrays, metadata
