"""What the caller sets: observability limits and measured conditions."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["ObservingLimits", "Conditions"]


@dataclass(frozen=True)
class ObservingLimits:
    """Observability limits (astroplan's constraints, evaluated on the same geometry).

    ``min_altitude_deg`` None -> the site's limit; ``max_airmass`` None -> no limit;
    ``sun_max_altitude_deg`` -12 (nautical twilight) by default; ``min_moon_separation_deg``
    10 deg: closer than that the KS91 model and scattered light in the telescope are not
    trustworthy, whatever the contamination model says.
    """

    min_altitude_deg: float | None = None
    max_airmass: float | None = None
    sun_max_altitude_deg: float = -12.0
    min_moon_separation_deg: float = 10.0


@dataclass(frozen=True)
class Conditions:
    """Measured conditions that override the predictions.

    ``seeing_arcsec``: zenith V-band FWHM (scaled by airmass^0.6); ``transparency``: the
    star's flux fraction, (0, 1]; ``sky_sb``: a measured total V sky brightness
    (mag/arcsec^2) that replaces the model's total (the solar-type components are scaled
    together to match it). Seeing and sky: a scalar, per target (n_targets,) or per
    (target, slot) (each slot's value holds over its block); see :mod:`skyaware_sched.forecast`.
    With ``transparency`` below 1 and no ``sky_sb``, slots with moonlight or twilight are
    flagged ``needs_measured_sky`` and never under budget (clouds scatter that light into
    the fibre; docs/forecast.md).
    """

    seeing_arcsec: object = None
    transparency: float = 1.0
    sky_sb: object = None

    def __post_init__(self):
        if self.seeing_arcsec is not None:
            seeing = np.asarray(self.seeing_arcsec, dtype=float)
            if not np.all((seeing >= 0.1) & (seeing <= 10.0)):
                raise InputError(f"seeing must be 0.1-10 arcsec, got {self.seeing_arcsec}",
                                 field="seeing")
        if not (0.0 < self.transparency <= 1.0):
            raise InputError(f"transparency must be in (0, 1], got {self.transparency}",
                             field="transparency")
        if self.sky_sb is not None:
            sky = np.asarray(self.sky_sb, dtype=float)
            if not np.all((sky >= 10.0) & (sky <= 30.0)):
                raise InputError(f"measured sky must be 10-30 V mag/arcsec^2, got "
                                 f"{self.sky_sb}", field="sky")
