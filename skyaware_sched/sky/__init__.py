"""V-band sky brightness and its solar-type part (moonlight, twilight, zodiacal light).

One module a concept: :mod:`.units` (mag/arcsec^2 <-> nL), :mod:`.moon` (Krisciunas &
Schaefer 1991), :mod:`.darksky` (KS91 eq. 2 and the split of a site's dark sky),
:mod:`.zodiacal` (Leinert et al. 1998), :mod:`.twilight` (Patat et al. 2006 + rubin_sim
shape), :mod:`.model` (:class:`SkyModel`). Equations, sources and choices: docs/sky.md.
"""
from .model import COMPONENTS, IS_SOLAR, SkyBrightness, SkyModel
from .moon import ks91_moon_brightness, ks91_moon_nl
from .units import add_sb, nl_to_sb, sb_to_nl

__all__ = ["SkyModel", "SkyBrightness", "COMPONENTS", "IS_SOLAR", "ks91_moon_brightness",
           "ks91_moon_nl", "sb_to_nl", "nl_to_sb", "add_sb"]
