"""Figures and numbers for docs/simulation_forward.md (forward model of the simulator).

Run:  python docs/figures/sim_forward_figures.py
Writes docs/figures/sim_forward_spectrum.png and docs/figures/sim_forward_counts.png and
prints the numbers quoted in the document.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from skyaware_sched.instruments import load_instrument  # noqa: E402
from skyaware_sched.simulate import photometry as phot  # noqa: E402
from skyaware_sched.simulate.ccf import CCFOperator, fit_gaussian, gaussian_model  # noqa: E402
from skyaware_sched.simulate.forward import ForwardModel  # noqa: E402
from skyaware_sched.simulate.spectra import (  # noqa: E402
    default_spectrum, log_wave_grid)

HERE = Path(__file__).resolve().parent


def spectrum_figure():
    spec = default_spectrum()
    hi = log_wave_grid(5160.0, 5200.0, 0.1)
    flux_hi = spec.normalised(hi)
    inst = dataclasses.replace(load_instrument("neid-hr"), wave_min_A=4400.0, wave_max_A=6000.0,
                               n_orders=20)
    m = ForwardModel(inst)
    norm = m.star_template() / m.star_continuum
    # the DRS box CCF (ESPRESSO_G2 mask, 0.5 km/s boxes, weights = contrast) and its fit
    v = np.arange(-20.0, 20.01, 0.25)
    ccf = CCFOperator(m.wave, velocities_kms=v)(norm)
    fit = fit_gaussian(v, ccf)
    fwhm, contrast = fit.fwhm_kms, fit.contrast

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw={"width_ratios": [2.2, 1]})
    a1.plot(hi, flux_hi, lw=0.6, color="0.6", label="synthetic G2, 0.1 km/s sampling")
    o = int(np.argmin(np.abs(m.format.blaze_wave - 5180.0)))
    sel = (m.wave[o] > 5160) & (m.wave[o] < 5200)
    a1.step(m.wave[o][sel], norm[o][sel], where="mid", lw=0.8, color="C0",
            label="R = 100000, 5 px/FWHM (NEID HR)")
    a1.set(xlabel="air wavelength [A]", ylabel="normalised flux", ylim=(0, 1.05),
           title="Mg I b region")
    a1.legend(loc="lower left", fontsize=8)
    a2.plot(v, ccf / fit.offset, "k.", ms=3, label="CCF, ESPRESSO_G2 mask")
    a2.plot(v, gaussian_model(v, fit.params) / fit.offset, "C3", lw=1, label=f"Gaussian: FWHM {fwhm:.2f} km/s\n"
                                                      f"contrast {contrast:.3f}")
    a2.set(xlabel="velocity [km/s]", ylabel="normalised CCF", title="CCF 4400-6000 A")
    a2.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(HERE / "sim_forward_spectrum.png", dpi=130)
    plt.close(fig)
    return fwhm, contrast


def counts_figure():
    t0 = time.time()
    m = ForwardModel("neid-hr")
    star = m.star_template()
    t_star = time.time() - t0
    dv = np.arange(-30.0, 30.01, 0.25)
    t0 = time.time()
    sky = m.sky_template(dv)
    t_sky = time.time() - t0
    m32 = ForwardModel("neid-hr", dtype=np.float32)
    t0 = time.time()
    sky32 = m32.sky_template(dv)
    t_sky32 = time.time() - t0
    del sky32
    v8 = m.star_scale(8.0)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.8))
    for o in range(0, m.n_orders, 1):
        a1.plot(m.wave[o], v8 * star[o], lw=0.3, color="C0")
        a1.plot(m.wave[o], m.sky_scale(20.0) * sky[120, o], lw=0.3, color="C1")
    a1.plot([], [], color="C0", label="star V = 8")
    a1.plot([], [], color="C1", label="sky 20 mag/arcsec$^2$ (science fibre)")
    a1.axhline(np.sqrt(m.read_noise_var), color="k", ls=":", lw=0.8, label="read noise (rms)")
    a1.set(yscale="log", xlabel="air wavelength [A]", ylabel="electrons per extracted pixel",
           title="NEID HR, 1200 s, airmass 1, 0.8\" seeing", ylim=(0.01, 1e5))
    a1.legend(fontsize=8, loc="lower right")
    w = np.linspace(3800, 6800, 61)
    for model, ls in (("racine3", "-"), ("moffat", "--")):
        for seeing in (0.6, 0.8, 1.2):
            inj = phot.injection_curve(w, m.fibre, seeing, model)
            a2.plot(w, inj, ls=ls, label=f"{model}, {seeing}\"")
    a2.set(xlabel="wavelength [A]", ylabel="fraction into the fibre",
           title="0.92\" octagonal fibre (flat-to-flat)")
    a2.legend(fontsize=7, ncol=2, loc="center right")
    fig.tight_layout()
    fig.savefig(HERE / "sim_forward_counts.png", dpi=130)
    plt.close(fig)
    return m, t_star, t_sky, t_sky32


if __name__ == "__main__":
    fwhm, contrast = spectrum_figure()
    print(f"CCF (NEID HR physics, 4400-6000 A, ESPRESSO_G2 mask, 0.5 km/s boxes): "
          f"FWHM {fwhm:.3f} km/s, contrast {contrast:.3f}")
    m, t_star, t_sky, t_sky32 = counts_figure()
    snr, e = m.snr_per_pixel(8.0)
    o = int(np.argmin(np.abs(m.format.blaze_wave - 5500.0)))
    j = int(np.argmin(np.abs(m.wave[o] - 5500.0)))
    sky0 = m.sky_continuum[o, j]
    print(f"format: {m.format.describe()}")
    print(f"V=8 star at 5500 A (order {m.format.orders[o]}, blaze {m.blaze[o, j]:.3f}): "
          f"{e:.0f} e-/pixel in {m.exptime_s:.0f} s, S/N {snr:.1f}")
    for sb in (18.0, 20.0, 21.45):
        print(f"sky {sb} mag/arcsec^2 continuum at 5500 A: {m.sky_scale(sb) * sky0:.2f} e-/pixel")
    print(f"injection at 5500 A: {m.metadata['injection_at_5500A']:.3f}; fibre area "
          f"{m.fibre.area_arcsec2:.4f} arcsec^2; PSF leak at 22\": {m.psf_leak_fraction():.2e}")
    b = m.bundle_counts(20.0)
    print(f"bundles at 20 mag/arcsec^2: {float(b.electrons):.3g} e- total, "
          f"{float(b.electrons_per_pixel):.1f} e-/pixel")
    print(f"timing: build + star_template {t_star:.2f} s; sky_template(241 dv) float64 "
          f"{t_sky:.2f} s, float32 {t_sky32:.2f} s")
    h = ForwardModel("harps", airmass=1.2, seeing_arcsec=1.0)
    print("HARPS V=6 60 s S/N at 5500 A:", h.snr_per_pixel(6.0, exptime_s=60.0))
    print("V=0 photons/s/cm^2/A at 5500 A:", float(phot.photon_flux_density_v0(5500.0)))
