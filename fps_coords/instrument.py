"""One object per site that converts between any two frames of the FPS stack in one call.

    >>> fps = Instrument("APO")
    >>> obs = fps.observation(ra=180.0, dec=30.0, position_angle=0.0, time="2026-04-01T06:00:00")
    >>> alpha, beta, ok = fps.convert(ra, dec, from_frame="icrs", to_frame="positioner",
    ...                               observation=obs, robot=positioner_ids, fiber="boss")

Frames, in stack order: ``icrs`` (ra, dec deg) <-> ``observed`` (alt, az deg) <-> ``field``
(phi, theta deg) <-> ``focal`` (x, y mm) <-> ``wok`` (x, y mm) <-> ``tangent`` (x, y mm, in
the frame of the given robot or GFA) <-> ``positioner`` (alpha, beta deg; robots) or
``guide`` (x, y pixels; GFAs). ``convert`` walks the stack forward or backward between any two
frames using the module functions (:mod:`fps_coords.sky`, ``field``, ``focal``, ``wok``,
``tangent``, ``positioner``, ``guide``), which are its exact building blocks.

Wavelength per point: from ``wavelength`` if given, else from the fibre (BOSS 0.54 um,
APOGEE 1.66 um, metrology fibre at the GFA wavelength 0.6231 um), and 0.6231 um for GFAs.
"""

from dataclasses import dataclass

import numpy as np

from . import field as _field
from . import focal as _focal
from . import guide as _guide
from . import positioner as _pos
from . import sky as _sky
from . import tangent as _tan
from . import wok as _wok
from ._arrays import as_float, broadcast, quiet, scalar
from .calibration import fiber_name, load_metrology
from .errors import ConfigurationError, InputError
from .sites import get_site
from .times import utc_jd
from .wavelength import WAVELENGTHS, wavelength_name

FRAMES = ("icrs", "observed", "field", "focal", "wok", "tangent", "positioner", "guide")
_ROBOT_CHAIN = FRAMES[:7]
_GFA_CHAIN = FRAMES[:6] + ("guide",)
_FIBER_WAVELENGTH = {"boss": "boss", "apogee": "apogee", "metrology": "gfa"}


@dataclass(frozen=True)
class Observation:
    """The context of one pointing: site, time (two-part UTC JD), field centre (ICRS deg),
    position angle (deg), scale, weather (C, hPa, 0-1), Earth orientation, and the boresight's
    observed alt, az and parallactic angle (deg, at the GFA wavelength)."""

    site: object
    utc: tuple
    ra: float
    dec: float
    position_angle: float
    scale: float
    temperature: float
    pressure: float
    humidity: float
    dut1: object
    polar_motion: object
    boresight: _sky.Boresight

    def sky_kwargs(self):
        return dict(site=self.site, time=self.utc, temperature=self.temperature, pressure=self.pressure,
                    humidity=self.humidity, dut1=self.dut1, polar_motion=self.polar_motion)

    def field_kwargs(self):
        b = self.boresight
        return dict(boresight_alt=b.alt, boresight_az=b.az, parallactic_angle=b.parallactic_angle)


class Instrument:
    """A site's FPS: the site, its metrology (robots, GFAs, fiducials, focal-plane models).

    ``site`` "APO" / "LCO" / Site; ``config`` another configuration folder; ``metrology`` another
    metrology folder. Loading happens here (on demand), never at import.
    """

    def __init__(self, site, *, config=None, metrology=None):
        self.site = get_site(site, config)
        self.metrology = load_metrology(self.site, folder=metrology, config=config)
        self.robots = self.metrology.robots
        self.gfas = self.metrology.gfas
        self.fiducials = self.metrology.fiducials

    def __repr__(self):
        return f"Instrument({self.site.name!r}, {len(self.robots)} robots, {len(self.gfas.gfa_id)} GFAs)"

    # ---------------------------------------------------------------- context
    def observation(self, *, ra, dec, position_angle, time, scale=None, temperature=None, pressure=None,
                    humidity=None, dut1=None, polar_motion=None, boresight=None):
        """An Observation of field centre (ra, dec deg ICRS) at ``time`` (UTC) with ``position_angle``
        (deg) and ``scale`` (default: the site's). ``boresight`` may give the observed boresight
        (a :class:`fps_coords.sky.Boresight`) instead of computing it."""
        ra = scalar("ra", ra)
        dec = scalar("dec", dec)
        if not -90.0 <= dec <= 90.0:
            raise ConfigurationError(f"field centre dec {dec} is outside [-90, 90]")
        pa = scalar("position_angle", position_angle)
        scale = self.site.scale if scale is None else scalar("scale", scale, positive=True)
        tc, phpa, rh = _sky.weather_for(self.site, temperature, pressure, humidity)
        utc = utc_jd(time)
        if boresight is None:
            boresight = _sky.boresight(ra, dec, site=self.site, time=utc, temperature=tc, pressure=phpa,
                                       humidity=rh, dut1=dut1, polar_motion=polar_motion)
        return Observation(self.site, utc, ra, dec, pa, scale, tc, phpa, rh, dut1, polar_motion, boresight)

    # ---------------------------------------------------------------- elements
    def robot_frame(self, robot):
        """(index, origin, x_hat, y_hat, offset) of robots (positioner ids / hole ids)."""
        idx = self.robots.index(robot)
        r = self.robots
        return idx, r.origin[idx], r.x_hat[idx], r.y_hat[idx], r.offset[idx]

    def robot_kinematics(self, robot, fiber="boss"):
        """Keyword arguments of positioner_to_tangent / tangent_to_positioner for robots and fibres."""
        idx = self.robots.index(robot)
        r = self.robots
        fxy = r.fiber_xy(fiber, idx)
        return dict(alpha_length=r.alpha_length[idx], fiber_x=fxy[..., 0], fiber_y=fxy[..., 1],
                    alpha_offset=r.alpha_offset[idx], beta_offset=r.beta_offset[idx])

    # ---------------------------------------------------------------- conversion
    @quiet
    def convert(self, a, b, *, from_frame, to_frame, observation=None, robot=None, gfa=None, fiber="boss",
                wavelength=None, pmra=0.0, pmdec=0.0, parallax=0.0, radial_velocity=0.0, epoch=2000.0,
                bin_x=1, bin_y=1, inverse="exact", nearest=False, intermediate=False):
        """Convert coordinates (a, b) from ``from_frame`` to ``to_frame`` (see the module doc).

        ``robot`` (positioner ids or hole ids, scalar or per point) or ``gfa`` (ids 1-6) picks the
        tangent frame, needed at and beyond ``tangent``. ``fiber`` ("boss", "apogee",
        "metrology"; scalar or per point) picks the fibre for ``positioner``. Proper motion
        keywords apply at the ``icrs`` edge (see :func:`fps_coords.sky.icrs_to_observed`).

        Returns ``(a, b, ok)``; with ``intermediate=True`` also a dict {frame: (a, b, ok)} of every
        frame passed through (``ok`` there is that stage's own flag). The final ``ok`` is True
        only where every stage passed: finite, above the horizon, inside the field model,
        reachable by the fibre (an APOGEE fibre only exists in ApogeeBoss holes) or on the chip.
        """
        for name, fr in (("from_frame", from_frame), ("to_frame", to_frame)):
            if fr not in FRAMES:
                raise ConfigurationError(f"{name} {fr!r} is not one of {FRAMES}")
        if inverse not in ("exact", "polynomial"):
            raise ConfigurationError(f"inverse must be 'exact' or 'polynomial', got {inverse!r}")
        a, b = broadcast(a=a, b=b)
        shape = a.shape
        if robot is not None and gfa is not None:
            raise ConfigurationError("give robot= or gfa=, not both")
        chain = _GFA_CHAIN if gfa is not None else _ROBOT_CHAIN
        for fr in (from_frame, to_frame):
            if fr not in chain:
                raise ConfigurationError(
                    f"frame {fr!r} needs {'gfa=' if fr == 'guide' else 'robot='} (the {fr} frame of that element)")
        i0, i1 = chain.index(from_frame), chain.index(to_frame)
        lo, hi = min(i0, i1), max(i0, i1)
        if hi >= chain.index("tangent") and robot is None and gfa is None:
            raise ConfigurationError(f"converting {from_frame} -> {to_frame} needs robot= or gfa=")
        # Edges icrs-observed and observed-field need the pointing; focal-wok needs PA and scale.
        needs_obs = lo < chain.index("field") or (lo <= chain.index("focal") and hi >= chain.index("wok"))
        if needs_obs and observation is None:
            raise ConfigurationError(f"converting {from_frame} -> {to_frame} needs observation=")

        ctx = _Context(self, shape, observation, robot, gfa, fiber, wavelength, nearest, inverse,
                       dict(pmra=pmra, pmdec=pmdec, parallax=parallax, radial_velocity=radial_velocity, epoch=epoch),
                       bin_x, bin_y)
        ok = np.isfinite(a) & np.isfinite(b)
        stages = {from_frame: (a, b, ok.copy())}
        step = 1 if i1 >= i0 else -1
        for i in range(i0, i1, step):
            src, dst = chain[i], chain[i + step]
            a, b, sok = ctx.edge(src, dst, a, b)
            a, b, sok = (np.broadcast_to(v, shape) for v in (a, b, sok))
            ok = ok & sok
            stages[dst] = (a, b, sok)
        if intermediate:
            return a, b, ok, stages
        return a, b, ok


def _per_point(name, value, shape):
    """``value`` broadcast to the points' ``shape``, or an InputError naming ``name``."""
    try:
        return np.broadcast_to(value, shape)
    except ValueError:
        raise InputError(f"{name} of shape {np.shape(value)} does not broadcast to the points' shape {shape}") from None


class _Context:
    """Per-call, per-point context of Instrument.convert (robots, fibres, wavelengths)."""

    def __init__(self, inst, shape, obs, robot, gfa, fiber, wavelength, nearest, inverse, motion, bin_x, bin_y):
        self.inst, self.shape, self.obs = inst, shape, obs
        self.nearest, self.inverse = nearest, inverse
        self.motion = {k: _per_point(k, as_float(k, v), shape) for k, v in motion.items()}
        self.bins = dict(bin_x=bin_x, bin_y=bin_y)
        self.robot = None if robot is None else _per_point("robot", inst.robots.index(robot), shape)
        self.gfa = None if gfa is None else _per_point("gfa", inst.gfas.index(gfa), shape)
        if isinstance(fiber, str):
            self.fiber = fiber_name(fiber)
        else:
            self.fiber = _per_point(
                "fiber", np.array([fiber_name(f) for f in np.ravel(fiber)]).reshape(np.shape(fiber)), shape)
        if wavelength is not None:
            if isinstance(wavelength, str) or np.ndim(wavelength) == 0:
                self.wave = wavelength_name(wavelength, nearest=nearest)
            else:
                names = [wavelength_name(w, nearest=nearest) for w in np.ravel(wavelength)]
                self.wave = _per_point("wavelength", np.array(names).reshape(np.shape(wavelength)), shape)
        elif gfa is not None:
            self.wave = "gfa"
        elif isinstance(self.fiber, str):
            self.wave = _FIBER_WAVELENGTH[self.fiber]
        else:
            self.wave = np.vectorize(_FIBER_WAVELENGTH.get, otypes=[object])(self.fiber).astype(str)

    def _wave_groups(self):
        if isinstance(self.wave, str):
            return [(self.wave, None)]
        return [(w, self.wave == w) for w in np.unique(self.wave)]

    def _frame(self):
        if self.robot is not None:
            r = self.inst.robots
            i = self.robot
            return dict(origin=r.origin[i], x_hat=r.x_hat[i], y_hat=r.y_hat[i], offset=r.offset[i])
        g = self.inst.gfas
        i = self.gfa
        return dict(origin=g.origin[i], x_hat=g.x_hat[i], y_hat=g.y_hat[i])

    def _kinematics(self):
        r = self.inst.robots
        i = self.robot
        fxy = r.fiber_xy(self.fiber, i) if not isinstance(self.fiber, str) else r.fibers[self.fiber][i]
        present = np.ones(self.shape, bool)
        apogee = (self.fiber == "apogee") if not isinstance(self.fiber, str) else np.full(self.shape,
                                                                                          self.fiber == "apogee")
        present &= ~apogee | r.has_apogee[i]
        kw = dict(alpha_length=r.alpha_length[i], fiber_x=fxy[..., 0], fiber_y=fxy[..., 1],
                  alpha_offset=r.alpha_offset[i], beta_offset=r.beta_offset[i])
        return kw, present

    def _grouped(self, fn, a, b, **kw):
        groups = self._wave_groups()
        if len(groups) == 1:
            return fn(a, b, wavelength=groups[0][0], **kw)
        oa, ob, ok = np.full(self.shape, np.nan), np.full(self.shape, np.nan), np.zeros(self.shape, bool)
        for w, m in groups:
            extra = {k: (v[m] if np.shape(v) == self.shape else v) for k, v in kw.items()}
            oa[m], ob[m], ok[m] = fn(a[m], b[m], wavelength=w, **extra)
        return oa, ob, ok

    def edge(self, src, dst, a, b):
        obs, inst = self.obs, self.inst
        if {src, dst} == {"icrs", "observed"}:
            fn = _sky.icrs_to_observed if src == "icrs" else _sky.observed_to_icrs
            motion = self.motion
            wl = self.wave if isinstance(self.wave, str) else np.vectorize(WAVELENGTHS.get, otypes=[float])(self.wave)
            return fn(a, b, wavelength=wl, **obs.sky_kwargs(), **motion)
        if {src, dst} == {"observed", "field"}:
            fn = _field.observed_to_field if src == "observed" else _field.field_to_observed
            return fn(a, b, **obs.field_kwargs())
        if {src, dst} == {"field", "focal"}:
            if src == "field":
                return self._grouped(lambda x, y, wavelength: _focal.field_to_focal(
                    x, y, site=inst.site, wavelength=wavelength, nearest=self.nearest), a, b)
            return self._grouped(lambda x, y, wavelength: _focal.focal_to_field(
                x, y, site=inst.site, wavelength=wavelength, nearest=self.nearest, inverse=self.inverse), a, b)
        if {src, dst} == {"focal", "wok"}:
            ox, oy = inst.metrology.wok_offset
            if src == "focal":
                return _wok.focal_to_wok(a - ox, b - oy, position_angle=obs.position_angle, scale=obs.scale)
            x, y, ok = _wok.wok_to_focal(a, b, position_angle=obs.position_angle, scale=obs.scale)
            return x + ox, y + oy, ok
        if {src, dst} == {"wok", "tangent"}:
            fn = _tan.wok_to_tangent if src == "wok" else _tan.tangent_to_wok
            return fn(a, b, **self._frame())
        if {src, dst} == {"tangent", "positioner"}:
            kw, present = self._kinematics()
            if src == "tangent":
                al, be, ok = _pos.tangent_to_positioner(a, b, **kw)
                return np.where(present, al, np.nan), np.where(present, be, np.nan), ok & present
            x, y, ok = _pos.positioner_to_tangent(a, b, **kw)
            return x, y, ok & present
        if {src, dst} == {"tangent", "guide"}:
            fn = _guide.tangent_to_guide if src == "tangent" else _guide.guide_to_tangent
            return fn(a, b, **self.bins)
        raise AssertionError(f"no edge {src} -> {dst}")  # unreachable: chains only hold neighbours
