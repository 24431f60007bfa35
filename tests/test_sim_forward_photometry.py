"""Flux scale, atmosphere, PSF and fibre injection of the forward model, against
published zero points, analytic limits and an independent 2-D integration."""
from __future__ import annotations

import dataclasses

import astropy.units as u
import numpy as np
import pytest

from skyaware_sched.instruments import load_instrument
from skyaware_sched.simulate import photometry as phot
from skyaware_sched.simulate.forward import ForwardModel


def test_v0_photon_flux_matches_bessell_zero_point():
    """Bessell (1998, A&A 333, 231): V = 0 is 3.63e-9 erg/s/cm^2/A at 5448 A, i.e.
    ~1000 photons/s/cm^2/A at 5500 A (3.63e-9 * 5500 A / hc = 1005)."""
    ref = 3.63e-9 * 5500.0 / (phot.H_ERG_S * phot.C_A_S)
    assert ref == pytest.approx(1005.0, rel=1e-3)
    got = phot.photon_flux_density_v0(5500.0)
    assert got == pytest.approx(ref, rel=0.05)


def test_v0_source_is_near_ab_zero_in_speclite():
    """speclite's own AB magnitude of the V = 0 solar SED: |V_AB - V_Vega| is a few
    hundredths for the Bessell V band (m_AB - m_Vega = 0.02, Blanton & Roweis 2007)."""
    w, f = phot.calspec_sun()
    flam = f * 10 ** (0.4 * phot.SUN_V_MAG)
    m_ab = phot.bessell_v().get_ab_magnitude(flam * u.erg / u.s / u.cm ** 2 / u.AA, w * u.AA)
    assert abs(m_ab) < 0.05


def test_moffat_encircled_energy_analytic_and_numeric():
    psf = phot.MoffatPSF(1.0)  # beta 4.765
    r = np.linspace(0, 5, 20001)
    numeric = np.concatenate([[0], np.cumsum(0.5 * (psf.intensity(r[1:]) * r[1:]
                                                    + psf.intensity(r[:-1]) * r[:-1]) * np.diff(r))]) * 2 * np.pi
    assert np.allclose(numeric, psf.encircled_energy(r), atol=2e-6)
    # half of the peak at r = FWHM / 2
    assert psf.intensity(0.5) == pytest.approx(0.5 * psf.intensity(0.0), rel=1e-9)


def test_racine3_has_requested_fwhm_and_heavier_wings():
    psf = phot.make_psf("racine3", 0.8)
    assert psf.intensity(0.4) == pytest.approx(0.5 * psf.intensity(0.0), rel=1e-9)
    single = phot.make_psf("moffat", 0.8)
    assert psf.encircled_energy(3.0) < single.encircled_energy(3.0)  # aureole


def test_gaussian_limit_in_circular_aperture():
    """beta -> infinity: a Moffat tends to a Gaussian; EE(r) = 1 - exp(-r^2 / 2 s^2)."""
    fwhm = 1.0
    sigma = fwhm / 2.354820045
    psf = phot.MoffatPSF(fwhm, ((1.0, 2000.0, 1.0),))
    fibre = phot.FibreShape("circle", 1.0, "diameter")
    assert fibre.injection(psf) == pytest.approx(1 - np.exp(-0.5 ** 2 / (2 * sigma ** 2)), abs=1e-3)


def _grid_injection(psf, fibre, n=1601):
    """Independent check: sum the PSF over a fine grid of points inside the polygon
    (half-plane tests on the polygon's sides)."""
    a = fibre.apothem_arcsec
    half = a / np.cos(np.pi / fibre.n_sides) * 1.001
    x = np.linspace(-half, half, n)
    dx = x[1] - x[0]
    xx, yy = np.meshgrid(x, x)
    inside = np.ones_like(xx, dtype=bool)
    for k in range(fibre.n_sides):
        ang = 2 * np.pi * (k + 0.5) / fibre.n_sides  # outward normals at the side midpoints
        inside &= xx * np.cos(ang) + yy * np.sin(ang) <= a
    return float(np.sum(psf.intensity(np.hypot(xx, yy))[inside]) * dx * dx)


@pytest.mark.parametrize("shape", ["octagon", "hexagon", "square"])
def test_polygon_injection_against_grid_integration(shape):
    psf = phot.make_psf("racine3", 0.8)
    fibre = phot.FibreShape(shape, 0.92, "flat_to_flat")
    assert fibre.injection(psf) == pytest.approx(_grid_injection(psf, fibre), abs=2e-3)


def test_racine3_aureole_matches_papers_sky_fibre_leak():
    """Roy et al. 2020 sect. 3.3: with the star at V = 12 the sky fibre (22" away) receives
    0.001% extra flux at 17 mag/arcsec^2 and 0.08% at 21.45. Our 3-Moffat at 0.8" seeing
    (the paper's PSF is not published) must reproduce both within a factor of 2."""
    m = ForwardModel("neid-hr")
    leak = m.psf_leak_fraction() * 10 ** (-0.4 * 0.15 * m.airmass)  # star above -> at fibre head
    for sky, paper in ((17.0, 1e-5), (21.45, 8e-4)):
        ratio = leak * 10 ** (-0.4 * 12.0) / (10 ** (-0.4 * sky) * m.fibre.area_arcsec2)
        assert paper / 2 < ratio < paper * 2, (sky, ratio)
    # the offset-fibre integral against the point estimate I(d) * area
    psf = phot.make_psf("racine3", 0.8)
    assert phot.psf_leak_fraction(psf, m.fibre, 22.0) == pytest.approx(
        psf.intensity(22.0) * m.fibre.area_arcsec2, rel=2e-3)


def test_fibre_geometry():
    octo = phot.FibreShape("octagon", 1.0, "flat_to_flat")
    assert octo.area_arcsec2 == pytest.approx(2 * (np.sqrt(2) - 1))
    corner = phot.FibreShape("octagon", 1.0 / np.cos(np.pi / 8), "corner_to_corner")
    assert corner.area_arcsec2 == pytest.approx(octo.area_arcsec2)
    assert phot.FibreShape("circle", 1.0, "diameter").area_arcsec2 == pytest.approx(np.pi / 4)
    # the octagon lies between its inscribed and circumscribed circles
    psf = phot.make_psf("moffat", 0.8)
    assert psf.encircled_energy(0.5) < octo.injection(psf) < psf.encircled_energy(0.5 / np.cos(np.pi / 8))


def test_extinction_curve():
    k = phot.extinction_curve(np.array([4000.0, 5500.0, 6800.0]), 0.15, 2091.0)
    assert k[1] == pytest.approx(0.15, abs=1e-9)
    assert k[0] > k[1] > k[2]
    # Rayleigh part ~ lambda^-4.08; sea-level optical depth 0.097 at 550 nm (Bucholtz 1995)
    r = phot.rayleigh_extinction(np.array([4000.0, 8000.0]))
    assert r[0] / r[1] == pytest.approx(2 ** 4.08, rel=0.02)
    assert phot.rayleigh_extinction(5500.0) / 1.0857 == pytest.approx(0.097, rel=0.03)


def test_tilted_sed_keeps_v_band_counts():
    grid = np.linspace(4600, 7100, 2501)
    base = phot.photon_flux_density_v0(grid)
    tilted = base * phot.tilted_sed_factor(grid, 2.0)
    assert phot.v_band_photon_weight(grid, tilted) == pytest.approx(
        phot.v_band_photon_weight(grid, base), rel=1e-4)
    assert tilted[-1] / base[-1] > tilted[0] / base[0]


@pytest.fixture(scope="module")
def small_inst():
    return dataclasses.replace(load_instrument("neid-hr"), wave_min_A=5400.0, wave_max_A=5600.0,
                               n_orders=3)


def test_sky_scales_with_fibre_area_star_does_not(small_inst):
    a = ForwardModel(small_inst)
    big = ForwardModel(dataclasses.replace(small_inst, fibre_size_arcsec=1.84))
    assert np.allclose(big.sky_continuum / a.sky_continuum, 4.0)
    ratio = big.star_continuum / a.star_continuum
    assert 1.0 < ratio.max() < 1.0 / a.injection.max() + 1e-9
    # sky: no extinction, no injection loss; star: both
    assert np.allclose(a.sky_continuum / a._unit_electrons, a.fibre.area_arcsec2)
    assert np.allclose(a.star_continuum / a._unit_electrons, a.extinction * a.injection)


def test_absolute_counts_by_hand(small_inst):
    """Electrons per pixel at the blaze peak, from the published V = 0 photon flux by hand."""
    m = ForwardModel(small_inst, airmass=1.0)
    o = m.n_orders // 2
    j = int(np.argmax(m.blaze[o]))
    w = m.wave[o, j]
    area = np.pi / 4 * 350.0 ** 2 * (1 - 0.33 ** 2)
    pix_A = w * m.format.pixel_kms / 299792.458
    expected = (phot.photon_flux_density_v0(w) / m.line_blanketing[o, j] * area * 0.10 * pix_A
                * 1200.0 * m.extinction[o, j] * m.injection[o, j] * m.blaze[o, j])
    assert m.star_continuum[o, j] == pytest.approx(expected, rel=1e-9)
    # the continuum under the lines is a few per cent above the blanketed mean flux
    assert 1.0 < m.star_continuum[o, j] / (1000.0 * area * 0.1 * pix_A * 1200.0 * m.extinction[o, j]
                                           * m.injection[o, j] * m.blaze[o, j]) < 1.15


def test_model_flux_averages_to_calspec(small_inst):
    """Lines included, the model star's flux averaged over 100 A equals the CALSPEC V = 0
    flux there (the line blanketing is not counted twice)."""
    m = ForwardModel(small_inst)
    per_photon = m.star_template() / (m.format.pixel_width_A * m.instrument.collecting_area_cm2
                                      * 0.10 * m.blaze * m.exptime_s * m.extinction * m.injection)
    w = m.wave.ravel()
    order = np.argsort(w)
    w, f = w[order], per_photon.ravel()[order]
    sel = (w > 5450) & (w < 5550)
    assert np.mean(f[sel]) == pytest.approx(np.mean(phot.photon_flux_density_v0(w[sel])), rel=0.01)


def test_bundle_counts_linear(small_inst):
    m = ForwardModel(small_inst)
    c20 = m.bundle_counts(20.0)
    c15 = m.bundle_counts(np.array([15.0, 20.0]))
    assert c15.electrons[0] / c15.electrons[1] == pytest.approx(100.0)
    assert c15.electrons[1] == pytest.approx(c20.electrons)
    b = small_inst.bundle
    assert c20.n_pixels == b.n_bundles * b.pixels_per_bundle
    assert c20.read_noise_var == pytest.approx(c20.n_pixels * b.read_noise_e ** 2)
    half = m.bundle_counts(20.0, exptime_s=600.0)
    assert half.electrons == pytest.approx(0.5 * c20.electrons)
