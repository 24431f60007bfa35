"""Surface-brightness units: V mag/arcsec^2 <-> nanoLamberts, and adding sky components.

Krisciunas & Schaefer 1991 (PASP 103, 1033; their eq. 1, after Garstang 1986, PASP 98, 364,
eq. 19) convert V surface brightness to nanoLamberts with

    B [nL] = 34.08 exp(20.7233 - 0.92104 V),     V = 22.49989 - 1.085729 ln(B / 34.08).

Sky components are added in flux (nL), never in magnitudes. A component of zero flux has
surface brightness +inf (``10**(-0.4 * inf) == 0`` downstream).
"""
from __future__ import annotations

import numpy as np

__all__ = ["sb_to_nl", "nl_to_sb", "add_sb"]

_A = 20.7233
_B = 0.92104
_B0 = 34.08


def sb_to_nl(sb_vmag_arcsec2):
    """V mag/arcsec^2 -> nanoLamberts (KS91 eq. 1)."""
    return _B0 * np.exp(_A - _B * np.asarray(sb_vmag_arcsec2, dtype=float))


def nl_to_sb(b_nl):
    """nanoLamberts -> V mag/arcsec^2 (KS91 eq. 1); 0 nL -> +inf."""
    b = np.asarray(b_nl, dtype=float)
    with np.errstate(divide="ignore"):
        return (_A - np.log(b / _B0)) / _B


def add_sb(*sbs):
    """Total surface brightness of components given in V mag/arcsec^2 (added in flux)."""
    return nl_to_sb(sum(sb_to_nl(s) for s in sbs))
