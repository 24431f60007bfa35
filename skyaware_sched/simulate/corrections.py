"""Sky-contamination corrections (Roy et al. 2020, Sect. 3) and sky-fibre imperfections.

Every correction acts on three measurements of one exposure: the science-fibre CCF, the
sky-fibre CCF and the broadband (coherent fibre bundle) V counts. Each is *affine* in
them, so both engines use the same code: the Monte-Carlo engine applies it to noisy
realisations, the fast engine to the means and, through :meth:`Correction.fibre_weights`,
to the noise (a fit gradient ``g`` on the corrected CCF maps to a weight vector on the
sky-fibre CCF and a weight on the bundle counts).

Methods
-------
``none``
    The science CCF as measured.
``ccf_subtraction``
    corrected = science CCF - alpha * sky-fibre CCF, alpha = the relative scaling of the
    fibres (from their calibrated throughputs: the ratio of the model sky CCF continua in
    the science and sky fibres, = 1 / relative sky-fibre throughput).
``model_subtraction``
    The sky-fibre CCF's continuum (constant of a constant + Gaussian fit with the centre
    fixed at the known sky velocity and the width of the star's CCF; linear least squares)
    gives the sky brightness, sky_sb = 2.5 log10(constant / continuum) (paper Eq. 1); it
    scales a noiseless model sky spectrum (the solar template at the known dv), which is
    subtracted. By linearity, subtracting the model spectrum = subtracting its CCF.
``broadband``
    The bundle's V counts give the sky brightness (linear counts-sky relation, paper
    Sect. 3.4), which scales the same model.

Imperfections (paper Sect. 6, "Discussion") are parameters of the forward model
(``sky_fibre_throughput_ratio``: true sky-fibre throughput; ``sky_fibre_star_leak``: star
light in the sky fibre; ``sky_sed_slope``: a sky redder or bluer than the Sun). They change
the *true* spectra only; the corrections keep using the calibrated, solar models (nominal
sky-fibre throughput of the instrument file, solar SED, calibrated bundle relation).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

METHODS = ("none", "ccf_subtraction", "model_subtraction", "broadband")
#: Methods that need a sky fibre / a fibre bundle.
NEEDS_SKY_FIBRE = {"ccf_subtraction", "model_subtraction"}
NEEDS_BUNDLE = {"broadband"}


def check_method(method: str, instrument_capabilities: dict | None = None) -> str:
    """Validate a method name (and that the instrument supports it)."""
    if method not in METHODS:
        raise InputError(f"unknown correction method {method!r}; choose one of "
                         f"{', '.join(METHODS)}", field="method")
    caps = instrument_capabilities or {}
    if method in NEEDS_SKY_FIBRE and caps.get("sky_fibre") is False:
        raise InputError(f"method {method!r} needs a sky fibre, which this instrument "
                         "does not have (or uses for calibration)", field="method")
    if method in NEEDS_BUNDLE and caps.get("bundle") is False:
        raise InputError(f"method {method!r} needs a broadband sky monitor (fibre bundle), "
                         "which this instrument does not have", field="method")
    return method


def continuum_functional(velocities_kms, center_kms: float, sigma_kms: float,
                         window: np.ndarray) -> np.ndarray:
    """Weights h with continuum = h @ ccf: the constant of a linear least-squares fit of
    constant + Gaussian (centre ``center_kms``, width ``sigma_kms`` fixed) over ``window``.

    If the Gaussian lies outside the CCF grid the constant alone is fitted (the mean)."""
    v = np.asarray(velocities_kms, dtype=float)
    g = np.exp(-0.5 * ((v - center_kms) / sigma_kms) ** 2) * window
    cols = [window.astype(float)]
    if np.sum(g ** 2) > 1e-6 * np.sum(window):
        cols.append(g)
    x = np.stack(cols, axis=1)
    pinv = np.linalg.pinv(x)           # (n_par, n_v)
    return pinv[0]


@dataclass
class Correction:
    """An affine correction: corrected = sci - fibre_coef @ fib_ccf-ish terms (see below).

    corrected = science_ccf - alpha * fibre_ccf                     (ccf_subtraction)
              - model_ccf * (h @ fibre_ccf) / h_model               (model_subtraction)
              - model_ccf * bundle_counts / counts_per_unit_sky     (broadband)
    where model_ccf is the science-fibre CCF of the model sky for sky_scale = 1.
    """

    method: str
    alpha: float = 0.0
    h: np.ndarray | None = None
    h_model: float = 1.0
    model_ccf: np.ndarray | None = None
    counts_per_unit_sky: float = 1.0

    def apply(self, science_ccf, fibre_ccf=None, bundle_counts=None):
        """Corrected CCF(s); arrays (..., n_v), bundle_counts (...)."""
        sci = np.asarray(science_ccf, dtype=float)
        if self.method == "none":
            return sci
        if self.method == "ccf_subtraction":
            return sci - self.alpha * np.asarray(fibre_ccf)
        if self.method == "model_subtraction":
            k_hat = (np.asarray(fibre_ccf) @ self.h) / self.h_model
            return sci - k_hat[..., None] * self.model_ccf
        if self.method == "broadband":
            k_hat = np.asarray(bundle_counts, dtype=float) / self.counts_per_unit_sky
            return sci - np.asarray(k_hat)[..., None] * self.model_ccf
        raise InputError(f"unknown method {self.method!r}", field="method")

    def sky_estimate(self, fibre_ccf=None, bundle_counts=None):
        """Estimated sky scale (10**(-0.4 sky_sb) x exposure factor), for the model methods."""
        if self.method == "model_subtraction":
            return (np.asarray(fibre_ccf) @ self.h) / self.h_model
        if self.method == "broadband":
            return np.asarray(bundle_counts, dtype=float) / self.counts_per_unit_sky
        return None

    def fibre_weights(self, gradient):
        """For an RV gradient g on the corrected CCF: the weights (u, w) such that the RV
        responds to sky-fibre CCF noise as u @ d_fibre and to bundle noise as w * d_counts."""
        g = np.asarray(gradient, dtype=float)
        zero_u = np.zeros_like(g)
        if self.method == "none":
            return zero_u, np.zeros(g.shape[:-1])
        if self.method == "ccf_subtraction":
            return -self.alpha * g, np.zeros(g.shape[:-1])
        gm = g @ self.model_ccf
        if self.method == "model_subtraction":
            return -(gm / self.h_model)[..., None] * self.h, np.zeros(g.shape[:-1])
        if self.method == "broadband":
            return zero_u, -gm / self.counts_per_unit_sky
        raise InputError(f"unknown method {self.method!r}", field="method")
