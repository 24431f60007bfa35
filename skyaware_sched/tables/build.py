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

#: Laws of the stored fields (interfaces.md "Simulator grid API", simulate/engines.py):
#: physical = stored * rho**p * F_star**star_power * (t/t0)**exptime_power with rho = F_sky /
#: F_star and F = 10**(-0.4 mag); p (``rho_power``) is measured per table at the grid's
#: small-rho edge (default below if it cannot be). In the file the law is written as
#: star_flux_power = star_power - p, sky_flux_power = p.
FIELD_LAWS = {
    "bias_ms": dict(name="bias_norm", unit="m/s", star_power=0.0, rho_power=1.0,
                    exptime_power=0.0, interpolation="linear",
                    doc="signed bias / rho**p: linear in the flux ratio rho uncorrected "
                        "(FACTS 2)"),
    "var_sky_photon_ms2": dict(name="var_sky_photon_norm", unit="(m/s)^2", star_power=-1.0,
                               rho_power=1.0, exptime_power=-1.0, interpolation="log",
                               doc="ln(sky photon variance (science + sky fibre, bundle) / "
                                   "(rho**p / F_star))"),
    "var_read_ms2": dict(name="var_read_norm", unit="(m/s)^2", star_power=-2.0, rho_power=0.0,
                         exptime_power=-2.0, interpolation="log",
                         doc="ln(read-noise variance / (rho**p / F_star^2))"),
    "var_star_ms2": dict(name="var_star_norm", unit="(m/s)^2", star_power=-1.0, rho_power=0.0,
                         exptime_power=-1.0, interpolation="log",
                         doc="ln(star-photon variance a correction mixes in / "
                             "(rho**p / F_star))"),
}
_LOG_FLOOR = 1e-300


def _flux(mag):
    return 10.0 ** (-0.4 * np.asarray(mag, dtype=np.float64))


def measure_rho_power(base: np.ndarray, rho: np.ndarray, *, default: float) -> float:
    """Power p of rho at the grid's small-rho edge: slope of log max_dv |base| vs log rho.

    ``base`` (n_vmag, n_sky, n_dv) is a field with its star-flux law divided out, ``rho``
    (n_vmag, n_sky, 1). Uses the two smallest-rho cells (brightest star, faintest skies);
    rounded to the nearest integer when within 0.1 of it; ``default`` if not measurable.
    """
    amp = np.max(np.abs(base), axis=2)
    r = rho[..., 0]
    flat = np.argsort(r, axis=None)[:2]
    (i0, j0), (i1, j1) = (np.unravel_index(k, r.shape) for k in flat)
    a0, a1 = amp[i0, j0], amp[i1, j1]
    if not (a0 > 0 and a1 > 0) or r[i0, j0] == r[i1, j1]:
        return float(default)
    p = float(np.log(a1 / a0) / np.log(r[i1, j1] / r[i0, j0]))
    if not np.isfinite(p) or not -1.0 <= p <= 4.0:
        return float(default)
    return float(round(p)) if abs(p - round(p)) < 0.1 else round(p, 3)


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
    rho = _flux(S) / _flux(V)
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
        law = dict(FIELD_LAWS[key])
        base = value / _flux(V) ** law["star_power"]          # a function of (rho, dv)
        p = measure_rho_power(base, rho, default=law["rho_power"])
        law["rho_power"] = p
        norm = base / rho ** p
        if law["interpolation"] == "log":
            norm = np.log(np.maximum(norm, _LOG_FLOOR))
        arrays[law["name"]] = norm.astype(np.float32)
        star_power = law.pop("star_power")
        fields.append({"quantity": key, "star_flux_power": star_power - p,
                       "sky_flux_power": p, **law})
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
