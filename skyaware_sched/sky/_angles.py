"""Angle arguments: astropy Quantities or floats in degrees, checked against a range."""
from __future__ import annotations

import astropy.units as u
import numpy as np

from ..errors import InputError


def degrees(value, name: str, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """``value`` (Quantity or float/array in degrees) as a float array in degrees.

    Raises :class:`InputError` naming ``name`` when a finite value lies outside [lo, hi]
    (NaN passes through: it marks a missing value, not a bad one).
    """
    if isinstance(value, u.Quantity):
        try:
            arr = value.to_value(u.deg)
        except u.UnitConversionError:
            raise InputError(f"expected an angle, got unit {value.unit}", field=name) from None
    else:
        arr = value
    arr = np.asarray(arr, dtype=float)
    with np.errstate(invalid="ignore"):
        bad = np.zeros(arr.shape, dtype=bool)
        if lo is not None:
            bad |= arr < lo
        if hi is not None:
            bad |= arr > hi
    if np.any(bad):
        first = arr[bad].ravel()[0]
        raise InputError(f"angle {first:g} deg outside [{lo:g}, {hi:g}] deg", field=name)
    return arr
