"""Nights: when a night begins and ends at a site, and its candidate exposure starts.

A night is named by the local date of its evening. It runs from the Sun setting below
``sun_altitude_deg`` (-12 deg, nautical twilight, by default) to it rising above it the
next morning. :func:`night_window` and :func:`night_slots` give one night;
:func:`night_windows` and :func:`night_grid` (:class:`NightGrid`) a range of nights, with the
same definition and numbers, vectorised over nights (a semester).
"""
from __future__ import annotations

from dataclasses import dataclass
from datetime import date, datetime, time as dtime, timedelta

import astropy.units as u
import numpy as np
from astropy.time import Time

from ..ephemeris import SunMoon
from ..errors import InputError
from ..sites import load_site
from ..times import check_date
from .geometry import time_geometry
from .grid import SampleGrid

__all__ = ["night_window", "night_slots", "night_windows", "parse_night", "NightGrid",
           "night_grid", "reachable_slots", "share_geometry", "ALTITUDE_MARGIN_DEG"]

#: margin (deg) of the analytic altitude used to cut slots no target of a chunk can use
ALTITUDE_MARGIN_DEG = 1.0


def night_window(night, site, *, sun_altitude_deg: float = -12.0, step_min: float = 1.0):
    """(start, end) UTC Times of the night that begins on local date ``night`` at ``site``.

    The night runs from the Sun setting below ``sun_altitude_deg`` in the evening of that
    local date to it rising above it the next morning (found on a 1-minute grid from local
    noon to local noon, then refined linearly).
    """
    site = load_site(site)
    night = parse_night(night)
    noon = datetime.combine(night, dtime(12, 0), tzinfo=site.tz)
    grid = Time(noon) + np.arange(0.0, 24 * 60 + step_min, step_min) * u.min
    alt = SunMoon(grid, site.location).sun_alt_deg - sun_altitude_deg
    dark = alt < 0
    if not dark.any():
        raise InputError(f"the Sun never goes below {sun_altitude_deg} deg at {site.id} on the "
                         f"night of {night}", field="night")
    i0 = int(np.argmax(dark))
    i1 = len(dark) - 1 - int(np.argmax(dark[::-1]))

    def cross(i, j):
        f = alt[i] / (alt[i] - alt[j])
        return grid[i] + f * (grid[j] - grid[i])

    start = cross(i0 - 1, i0) if i0 > 0 else grid[0]
    end = cross(i1, i1 + 1) if i1 + 1 < len(grid) else grid[-1]
    return start, end


def night_slots(night, site, *, step=1 * u.min, sun_altitude_deg: float = -12.0) -> Time:
    """Candidate exposure start times covering the night (a uniform grid of ``step``)."""
    start, end = night_window(night, site, sun_altitude_deg=sun_altitude_deg)
    step_s = u.Quantity(step, u.s).value
    n = int(np.floor((end - start).to_value(u.s) / step_s)) + 1
    return start + np.arange(n) * step_s * u.s


def parse_night(value, field: str = "night", *, file=None, row=None) -> date:
    """A local date from ``YYYY-MM-DD`` or a date, in the years 1900-2200
    (:func:`skyaware_sched.times.check_date`); an InputError in one line otherwise."""
    if isinstance(value, datetime):
        value = value.date()
    if not isinstance(value, date):
        try:
            value = date.fromisoformat(str(value).strip())
        except ValueError:
            raise InputError(f"cannot read {value!r}: expected a local date such as "
                             "2027-03-15", file=file, row=row, field=field) from None
    return check_date(value, field=field, file=file, row=row)


def night_windows(nights, site, *, sun_altitude_deg: float = -12.0):
    """(starts, ends): UTC Times of the nights beginning on the local dates ``nights``.

    The same definition and numbers as :func:`skyaware_sched.forecast.night_window` (the Sun
    below ``sun_altitude_deg`` on a 1-minute grid from local noon, crossings interpolated
    linearly), vectorised over nights: the Sun is evaluated every 30 min, then on the
    1-minute grid only inside the two brackets that hold the crossings.
    """
    site = load_site(site)
    nights = list(nights)
    n = len(nights)
    if n == 0:
        return Time([], format="jd", scale="utc"), Time([], format="jd", scale="utc")
    noons = Time([datetime.combine(d, dtime(12, 0), tzinfo=site.tz) for d in nights]).utc
    noon_jd1, noon_jd2 = noons.jd1, noons.jd2

    def sun_alt(minutes):  # minutes (n, k) after each local noon -> Sun alt - limit
        t = Time(np.repeat(noon_jd1, minutes.shape[1]),
                 np.repeat(noon_jd2, minutes.shape[1]) + minutes.ravel() / 1440.0,
                 format="jd", scale="utc")
        return SunMoon(t, site.location).sun_alt_deg.reshape(minutes.shape) - sun_altitude_deg

    coarse = np.broadcast_to(np.arange(0.0, 1441.0, 60.0), (n, 25))
    alt_c = sun_alt(coarse)
    dark = alt_c < 0
    k0 = np.argmax(dark, axis=1)
    k1 = 24 - np.argmax(dark[:, ::-1], axis=1)
    regular = dark.any(axis=1) & (k0 > 0) & (k1 < 24)
    k0 = np.where(regular, k0, 1)
    k1 = np.where(regular, k1, 23)
    rows = np.arange(n)
    # bisection on the 1-minute lattice: evening (lo light, hi dark), morning (lo dark,
    # hi light); each step evaluates the Sun at both midpoints of every night at once
    e_lo, e_hi = 60 * (k0 - 1), 60 * k0
    m_lo, m_hi = 60 * k1, 60 * (k1 + 1)
    ae_lo, ae_hi = alt_c[rows, k0 - 1], alt_c[rows, k0]
    am_lo, am_hi = alt_c[rows, k1], alt_c[rows, k1 + 1]
    while np.any(e_hi - e_lo > 1) or np.any(m_hi - m_lo > 1):
        e_mid, m_mid = (e_lo + e_hi) // 2, (m_lo + m_hi) // 2
        a = sun_alt(np.stack([e_mid, m_mid], axis=1).astype(float))
        ae, am = a[:, 0], a[:, 1]
        go = e_hi - e_lo > 1
        to_hi = go & (ae < 0)
        to_lo = go & ~(ae < 0)
        e_hi, ae_hi = np.where(to_hi, e_mid, e_hi), np.where(to_hi, ae, ae_hi)
        e_lo, ae_lo = np.where(to_lo, e_mid, e_lo), np.where(to_lo, ae, ae_lo)
        go = m_hi - m_lo > 1
        to_lo = go & (am < 0)
        to_hi = go & ~(am < 0)
        m_lo, am_lo = np.where(to_lo, m_mid, m_lo), np.where(to_lo, am, am_lo)
        m_hi, am_hi = np.where(to_hi, m_mid, m_hi), np.where(to_hi, am, am_hi)
    start_min = e_lo + ae_lo / (ae_lo - ae_hi)
    end_min = m_lo + am_lo / (am_lo - am_hi)
    starts = Time(noon_jd1, noon_jd2 + start_min / 1440.0, format="jd", scale="utc")
    ends = Time(noon_jd1, noon_jd2 + end_min / 1440.0, format="jd", scale="utc")
    if not regular.all():  # polar day/night or a crossing near noon: the reference code
        s_jd, e_jd = starts.jd.copy(), ends.jd.copy()
        for i in np.flatnonzero(~regular):
            s, e = night_window(nights[i], site, sun_altitude_deg=sun_altitude_deg)
            s_jd[i], e_jd[i] = s.jd, e.jd
        starts = Time(s_jd, format="jd", scale="utc")
        ends = Time(e_jd, format="jd", scale="utc")
    return starts, ends


@dataclass
class NightGrid:
    """The slots of a range of nights: one uniform Time grid a night (as ``night_slots``)."""

    nights: list            # local dates
    segments: list          # list of Time (slot starts), one a night
    step_s: float
    offsets: np.ndarray     # (n_nights + 1,) first slot of each night
    site_id: str
    local_hour: np.ndarray  # (n_slots,) hours from local midnight (negative = evening)

    @property
    def n_slots(self) -> int:
        return int(self.offsets[-1])

    @property
    def night_of_slot(self) -> np.ndarray:
        return np.repeat(np.arange(len(self.nights)), np.diff(self.offsets))

    def starts(self) -> Time:
        return Time(np.concatenate([s.jd for s in self.segments]), format="jd", scale="utc")


def night_grid(start, end, site, *, step=10 * u.min, sun_altitude_deg: float = -12.0) -> NightGrid:
    """Slots of every night from local date ``start`` to ``end`` (inclusive)."""
    site = load_site(site)
    d0, d1 = parse_night(start, "start"), parse_night(end, "end")
    if d1 < d0:
        raise InputError(f"end {d1} is before start {d0}", field="end")
    if (d1 - d0).days > 3660:
        raise InputError("the date range is longer than 10 years", field="end")
    step_s = float(u.Quantity(step, u.min).to_value(u.s))
    if not (30.0 <= step_s <= 7200.0):
        raise InputError(f"step must be 0.5-120 minutes, got {step_s / 60:g}", field="step")
    nights = [d0 + timedelta(days=k) for k in range((d1 - d0).days + 1)]
    t0, t1 = night_windows(nights, site, sun_altitude_deg=sun_altitude_deg)
    counts = np.floor((t1.jd - t0.jd) * 86400.0 / step_s).astype(int) + 1
    segments, hours = [], []
    for d, s, k in zip(nights, t0, counts):
        seg = s + np.arange(k) * step_s * u.s
        segments.append(seg)
        midnight = Time(datetime.combine(d + timedelta(days=1), dtime(0, 0), tzinfo=site.tz))
        hours.append((seg.jd - midnight.utc.jd) * 24.0)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    return NightGrid(nights=nights, segments=segments, step_s=step_s, offsets=offsets,
                     site_id=site.id, local_hour=np.concatenate(hours))


def reachable_slots(coords, grid: NightGrid, lst_rad: np.ndarray, latitude_deg: float,
                    min_altitude_deg: float) -> tuple[list, np.ndarray]:
    """(segments, index): per night, the span of slots in which at least one of ``coords``
    can be above ``min_altitude_deg``, as Time segments, and those slots' indices in
    ``grid``. ``lst_rad`` (n_slots,) is the local mean sidereal time of each slot.

    The altitude is the hour-angle altitude of the catalogue RA/Dec lowered by
    :data:`ALTITUDE_MARGIN_DEG` (which covers precession since J2000 and aberration), so no
    observable slot is cut; a forecast's values do not depend on the cut, since each block
    is integrated on its own grid points.
    """
    lat = np.radians(latitude_deg)
    ra, dec = coords.ra.rad[:, None], coords.dec.rad[:, None]
    sin_alt = np.sin(lat) * np.sin(dec) + np.cos(lat) * np.cos(dec) * \
        np.cos(lst_rad[None, :] - ra)
    possible = np.degrees(np.arcsin(np.clip(sin_alt, -1, 1))) >= \
        min_altitude_deg - ALTITUDE_MARGIN_DEG
    segments, index = [], []
    for k, seg in enumerate(grid.segments):
        a, b = grid.offsets[k], grid.offsets[k + 1]
        w = np.flatnonzero(possible[:, a:b].any(axis=0))
        if len(w):
            segments.append(seg[w[0]:w[-1] + 1])
            index.append(np.arange(a + w[0], a + w[-1] + 1))
    return segments, (np.concatenate(index) if index else np.zeros(0, int))


def share_geometry(grid: NightGrid, site, max_block_s: float) -> None:
    """Compute the Sun, Moon and observer once on every night's full grid (blocks up to
    ``max_block_s``): each forecast of a chunk of targets over any of these slots then takes
    its subset (:func:`~skyaware_sched.forecast.time_geometry` keeps the last few grids)."""
    if grid.n_slots:
        time_geometry(SampleGrid(grid.segments, np.array([max_block_s]), grid.step_s).times,
                      load_site(site))
