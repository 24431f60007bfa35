"""The star's observing conditions read from a table: V_eff = V + delta_vmag(airmass, seeing).

Each shipped table's metadata ``star_conditions`` holds the offsets the simulator measured
through the CCF (:func:`skyaware_sched.simulate.conditions.condition_offsets`: chromatic
extinction and fibre injection, weighted as the CCF weighs the orders) on an (airmass,
seeing) grid. :class:`StarConditions` interpolates them bilinearly and carries the edge
slopes beyond the grid (the offsets are smooth there: extinction is linear in airmass, the
injection loss slowly varying in wide seeing).
"""
from __future__ import annotations

import numpy as np

from .format import TableError


def _cell(nodes: np.ndarray, x: np.ndarray):
    """Cell index and (unclipped) fraction: linear extrapolation from the edge cells."""
    i = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, nodes.size - 2)
    return i, (x - nodes[i]) / (nodes[i + 1] - nodes[i])


class StarConditions:
    """Effective-V offsets of one table's star (metadata ``star_conditions``)."""

    def __init__(self, meta: dict, *, file=None):
        try:
            self.airmass = np.asarray(meta["airmass"], dtype=float)
            self.seeing_arcsec = np.asarray(meta["seeing_arcsec"], dtype=float)
            self.delta_vmag = np.asarray(meta["delta_vmag"], dtype=float)
            self.reference = dict(meta["reference"])
        except (KeyError, TypeError, ValueError) as exc:
            raise TableError(f"unreadable star_conditions ({exc})", file=file) from None
        shape = (self.airmass.size, self.seeing_arcsec.size)
        if (self.delta_vmag.shape != shape or min(shape) < 2
                or not np.all(np.diff(self.airmass) > 0)
                or not np.all(np.diff(self.seeing_arcsec) > 0)
                or not np.all(np.isfinite(self.delta_vmag))):
            raise TableError("star_conditions: delta_vmag must be finite on increasing "
                             "airmass and seeing axes", file=file)
        self.k_ccf = float(meta.get("k_ccf", np.nan))
        self.site = meta.get("site")
        self.extinction_v = meta.get("extinction_v")
        self.metadata = meta

    def offset_mag(self, airmass, seeing_arcsec) -> np.ndarray:
        """delta_vmag for arrays of airmass and seeing FWHM (arcsec at 5500 A at that
        airmass), broadcast together."""
        x, s = np.broadcast_arrays(np.asarray(airmass, dtype=float),
                                   np.asarray(seeing_arcsec, dtype=float))
        i, tx = _cell(self.airmass, x)
        j, ts = _cell(self.seeing_arcsec, s)
        d = self.delta_vmag
        lo = d[i, j] + ts * (d[i, j + 1] - d[i, j])
        hi = d[i + 1, j] + ts * (d[i + 1, j + 1] - d[i + 1, j])
        return lo + tx * (hi - lo)
