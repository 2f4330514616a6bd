"""Night plans: a YAML file describing one simulated night (site, date, weather, truth, fields),
loaded and validated completely before anything is started.

Format (see ``config/plans/README.md`` for the full spec)::

    name: apo-2026-12-14
    site: APO
    night: {start: "2026-12-14T01:30:00", end: "2026-12-14T11:30:00"}   # UTC, dusk .. dawn
    boresight_rate_hz: 1.0          # pointing updates (= guider iterations) per sim second
    altitude_limit: 30.0            # optional, default the site's
    overhead_s: 300                 # between fields started with "next"
    weather: {temperature: {start: 8.0, end: 1.0, tau_h: 3.0}, humidity: 0.3}
    truth: {seed: 7, initial_error_ppm: 300, ppm_per_c: 15.0, drift_ppm_per_hour: 0.0,
            rotation_deg: 0.002, offset_mm: [0.01, -0.005], centroid_noise_pix: 0.05}
    fields:
      - {name: f01, field_id: 1001, ra: 7.0, dec: 25.0, position_angle: 0.0, start: next,
         exposure_s: 825, n_exposures: 4, design: generate, design_seed: 1}
      - {name: f02, design: f02.yaml, start: "2026-12-14T02:40:00", exposure_s: 900, n_exposures: 3}

Every problem raises :class:`PlanError` (an :class:`fps_coords.FPSError`) naming the plan file,
the field and the problem. :func:`load_plan` returns a :class:`Plan` whose :meth:`Plan.schedule`
gives the night's :class:`Slot` list (observed windows and skipped fields with their reason).
"""

import dataclasses
import math
import os

import numpy as np

from ..errors import ConfigurationError, FPSError
from ..sites import get_site
from ..sky import boresight
from ..times import jd_to_iso, jd_to_unix_ns, unix_ns_to_jd, utc_jd
from .truth import NS, TruthModel, WeatherModel


class PlanError(ConfigurationError):
    """A night plan that cannot run: the message names the plan file, the field and the problem."""


_TOP_KEYS = {"name", "site", "night", "boresight_rate_hz", "altitude_limit", "overhead_s", "weather", "truth",
             "fields", "description", "robots", "fvc"}
_ROBOTS_KEYS = {"moves", "broken", "blind_error_um", "seed"}
_FVC_KEYS = {"enabled", "turbulence_um", "max_images", "target_p90_um", "dark_fraction", "seed"}
_FIELD_KEYS = {"name", "field_id", "ra", "dec", "position_angle", "start", "exposure_s", "n_exposures", "design",
               "design_seed", "fill"}
_TRUTH_KEYS = {"seed", "initial_error_ppm", "ppm_per_c", "drift_ppm_per_hour", "rotation_deg", "offset_mm",
               "centroid_noise_pix"}
_WEATHER_KEYS = {"temperature", "humidity", "pressure"}
_SAMPLE_S = 300.0  # altitude sampling step of the checks


def _robots(path, doc, site, truth_seed):
    if not isinstance(doc, dict):
        raise PlanError(f"{path}: robots must be a mapping, got {doc!r}")
    _unknown(path, "robots", doc, _ROBOTS_KEYS)
    moves = doc.get("moves", True)
    if not isinstance(moves, bool):
        raise PlanError(f"{path}: robots: moves must be true or false, got {moves!r}")
    broken = doc.get("broken", [])
    if not isinstance(broken, list):
        raise PlanError(f"{path}: robots: broken must be a list of positioner ids, got {broken!r}")
    broken = tuple(_num(path, "robots", "broken", b, 1, 2**31 - 1, integer=True) for b in broken)
    if broken:
        from ..instrument import Instrument

        known = set(np.asarray(Instrument(site.name).robots.positioner_id).tolist())
        unknown = sorted(set(broken) - known)
        if unknown:
            raise PlanError(f"{path}: robots: broken robots {unknown} are not robots of the {site.name} wok")
    return RobotsPlan(moves=moves, broken=broken,
                      blind_error_um=float(_num(path, "robots", "blind_error_um", doc.get("blind_error_um", 50.0),
                                                0.0, 10000.0)),
                      seed=_num(path, "robots", "seed", doc.get("seed", truth_seed), 0, 2**31 - 1, integer=True))


def _fvc(path, doc, robots, truth_seed):
    if not isinstance(doc, dict):
        raise PlanError(f"{path}: fvc must be a mapping, got {doc!r}")
    _unknown(path, "fvc", doc, _FVC_KEYS)
    on = doc.get("enabled", robots.moves)  # (not "on": YAML 1.1 reads the key on as true)
    if not isinstance(on, bool):
        raise PlanError(f"{path}: fvc: enabled must be true or false, got {on!r}")
    if on and not robots.moves:
        raise PlanError(f"{path}: fvc: enabled needs robot moves (robots: moves is false)")
    return FVCPlan(on=on, turbulence_um=float(_num(path, "fvc", "turbulence_um", doc.get("turbulence_um", 0.0), 0.0, 50.0)),
                   max_images=_num(path, "fvc", "max_images", doc.get("max_images", 2), 1, 10, integer=True),
                   target_p90_um=float(_num(path, "fvc", "target_p90_um", doc.get("target_p90_um", 30.0), 1.0, 1000.0)),
                   dark_fraction=float(_num(path, "fvc", "dark_fraction", doc.get("dark_fraction", 0.01), 0.0, 1.0)),
                   seed=_num(path, "fvc", "seed", doc.get("seed", truth_seed), 0, 2**31 - 1, integer=True))


def iso(ns):
    """Unix ns -> 'YYYY-MM-DDTHH:MM:SS' (UTC)."""
    return jd_to_iso(*unix_ns_to_jd(int(ns)), ndp=0)


def hhmm(ns):
    return iso(ns)[11:16]


@dataclasses.dataclass
class FieldPlan:
    name: str
    field_id: int
    ra: float
    dec: float
    position_angle: float
    start: object  # "next" or Unix ns
    exposure_s: float
    n_exposures: int
    design: str  # "generate" or an absolute path
    design_seed: int = 0
    fill: float = 1.0


@dataclasses.dataclass(frozen=True)
class RobotsPlan:
    """The plan's ``robots`` mapping: ``moves`` (default true: every field starts with the
    planned move from the fold and ends by folding, executed by the simulated positioners);
    ``broken`` positioner ids that never move; ``blind_error_um`` (fibre RMS of the blind-move
    error, default 50); ``seed`` of that error (default the truth's seed)."""

    moves: bool = True
    broken: tuple = ()
    blind_error_um: float = 50.0
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class FVCPlan:
    """The plan's ``fvc`` mapping (issue 14): ``enabled`` (``on`` here; default: when the robots move) -- after every
    unfold the simulated Fibre Viewing Camera images the fibres and the FVC node corrects them, at
    most ``max_images`` images (default 2: one correction) or until the 90th percentile offset is
    within ``target_p90_um`` (30); ``turbulence_um`` (dome turbulence, 2-D RMS, default 0),
    ``dark_fraction`` (metrology fibres dark per image, 0.01), ``seed`` (default the truth's)."""

    on: bool = False
    turbulence_um: float = 0.0
    max_images: int = 2
    target_p90_um: float = 30.0
    dark_fraction: float = 0.01
    seed: int = 0


@dataclasses.dataclass
class Slot:
    """One field of the night: observed ``[start_ns, end_ns)`` with ``n_exposures``, or skipped
    (``skipped`` True) with ``reason``; ``note`` explains a shortened window."""

    field: FieldPlan
    start_ns: int
    end_ns: int
    n_exposures: int
    skipped: bool = False
    reason: str = ""
    note: str = ""
    design_file: str = ""


@dataclasses.dataclass
class Plan:
    path: str
    name: str
    site: object
    night_start_ns: int
    night_end_ns: int
    rate_hz: float
    altitude_limit: float
    overhead_s: float
    weather: WeatherModel
    truth: TruthModel
    fields: list
    robots: RobotsPlan = dataclasses.field(default_factory=RobotsPlan)
    fvc: FVCPlan = dataclasses.field(default_factory=FVCPlan)

    @property
    def period_ns(self):
        return int(round(NS / self.rate_hz))

    def align(self, t_ns):
        """The first boresight tick at or after ``t_ns`` (ticks are multiples of the period)."""
        p = self.period_ns
        return -(-int(t_ns) // p) * p

    def altitude(self, f, t_ns):
        return boresight(f.ra, f.dec, site=self.site, time=unix_ns_to_jd(int(t_ns))).alt

    def observable(self, f, t0, t1):
        """True when the field stays above the altitude limit from ``t0`` to ``t1`` (ns)."""
        n = max(2, int(math.ceil((t1 - t0) / (_SAMPLE_S * NS))) + 1)
        return all(self.altitude(f, t) >= self.altitude_limit for t in np.linspace(t0, t1, n))

    def schedule(self, rate_hz=None):
        """The night's slots, in plan order. ``rate_hz`` overrides the plan's boresight rate
        (start times are aligned to its ticks). Raises PlanError for fixed-time fields that
        cannot be observed; fields started with "next" that cannot be are skipped with a reason."""
        if rate_hz is not None:
            self.rate_hz = float(rate_hz)
        slots, cursor, first = [], self.night_start_ns, True
        for f in self.fields:
            exp_ns = int(round(f.exposure_s * NS))
            fixed = f.start != "next"
            start = int(f.start) if fixed else cursor + (0 if first else int(self.overhead_s * NS))
            if fixed and start < cursor:
                raise PlanError(f"{self.path}: field {f.name!r}: starts at {iso(start)}, before the previous "
                                f"field ends ({iso(cursor)})")
            start = self.align(start)
            n_ok, note = 0, ""
            for k in range(f.n_exposures):
                a, b = start + k * exp_ns, start + (k + 1) * exp_ns
                if b > self.night_end_ns:
                    note = f"past dawn ({hhmm(self.night_end_ns)}) after {k} of {f.n_exposures} exposures"
                    break
                if not self.observable(f, a, b):
                    note = (f"below the altitude limit {self.altitude_limit:g} deg at {hhmm(b)} after {k} of "
                            f"{f.n_exposures} exposures")
                    break
                n_ok += 1
            if n_ok == 0:
                reason = self._why_not(f, start, start + exp_ns)
                if fixed:
                    raise PlanError(f"{self.path}: field {f.name!r}: {reason} for its whole window "
                                    f"{iso(start)} .. {iso(start + f.n_exposures * exp_ns)}")
                slots.append(Slot(f, start, start, 0, skipped=True, reason=reason))
                continue
            end = start + n_ok * exp_ns
            slots.append(Slot(f, start, end, n_ok, note=note))
            cursor, first = end, False
        return slots

    def _why_not(self, f, a, b):
        if a >= self.night_end_ns or b > self.night_end_ns:
            return f"past dawn (starts {hhmm(a)}, dawn {hhmm(self.night_end_ns)})"
        alt_a, alt_b = self.altitude(f, a), self.altitude(f, b)
        if alt_b > alt_a:
            rise = next((t for t in range(a, self.night_end_ns, int(_SAMPLE_S * NS))
                         if self.altitude(f, t) >= self.altitude_limit), None)
            when = f", above it from {hhmm(rise)}" if rise is not None else ""
            return f"not risen (alt {alt_a:.1f} deg at {hhmm(a)} < limit {self.altitude_limit:g} deg{when})"
        return f"below the altitude limit (alt {min(alt_a, alt_b):.1f} deg < {self.altitude_limit:g} deg, setting)"

    def prepare_designs(self, slots, folder):
        """Design file of every observed slot: a given file as is, "generate" written to ``folder``
        (``generate_design`` at the slot's mid time, seeded). Returns the slots."""
        from ..design import generate_design, write_design
        from ..instrument import Instrument

        inst = None
        for s in slots:
            if s.skipped:
                continue
            f = s.field
            if f.design != "generate":
                s.design_file = f.design
                continue
            inst = inst or Instrument(self.site)
            mid = unix_ns_to_jd((s.start_ns + s.end_ns) // 2)
            obs = inst.observation(ra=f.ra, dec=f.dec, position_angle=f.position_angle, time=mid)
            targets, guide = generate_design(inst, obs, seed=f.design_seed, fill=f.fill)
            s.design_file = write_design(folder, f"{self.name}_{f.name}", site=self.site.name, field_id=f.field_id,
                                         design_id=f.field_id, ra=f.ra, dec=f.dec, position_angle=f.position_angle,
                                         time=iso((s.start_ns + s.end_ns) // 2), targets=targets, guide_stars=guide)
        return slots


# --------------------------------------------------------------------------- loading


def _num(path, where, key, value, lo=-math.inf, hi=math.inf, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not isinstance(value, int)):
        raise PlanError(f"{path}: {where}: {key} must be {'an integer' if integer else 'a number'}, got {value!r}")
    if not (math.isfinite(value) and lo <= value <= hi):
        raise PlanError(f"{path}: {where}: {key} {value!r} is outside [{lo}, {hi}]")
    return value


def _time(path, where, key, value):
    try:
        return jd_to_unix_ns(*utc_jd(value if not hasattr(value, "isoformat") else value.isoformat()))
    except FPSError as exc:
        raise PlanError(f"{path}: {where}: {key}: {exc}") from None


def _unknown(path, where, doc, allowed):
    extra = sorted(set(doc) - allowed)
    if extra:
        raise PlanError(f"{path}: {where}: unknown key(s) {extra}; allowed: {sorted(allowed)}")


def load_plan(path):
    """Read and validate a night plan (see the module doc). Raises PlanError."""
    from ..config import load_yaml_mapping

    path = str(path)
    doc = load_yaml_mapping(path, "night plan", PlanError)
    _unknown(path, "plan", doc, _TOP_KEYS)
    for key in ("site", "night", "fields"):
        if key not in doc:
            raise PlanError(f"{path}: plan has no {key!r}")
    try:
        site = get_site(doc["site"])
    except FPSError as exc:
        raise PlanError(f"{path}: site: {exc}") from None
    night = doc["night"]
    if not isinstance(night, dict) or set(night) != {"start", "end"}:
        raise PlanError(f"{path}: night must be {{start: <UTC>, end: <UTC>}}, got {night!r}")
    t0, t1 = _time(path, "night", "start", night["start"]), _time(path, "night", "end", night["end"])
    if not 0 < t1 - t0 <= 16 * 3600 * NS:
        raise PlanError(f"{path}: night: end {night['end']} must be after start {night['start']} (at most 16 h)")
    rate = _num(path, "plan", "boresight_rate_hz", doc.get("boresight_rate_hz", 1.0), 1e-4, 100.0)
    if rate <= 0:
        raise PlanError(f"{path}: plan: boresight_rate_hz must be > 0")
    alt_lim = _num(path, "plan", "altitude_limit", doc.get("altitude_limit", site.altitude_limit), 0.0, 89.0)
    overhead = _num(path, "plan", "overhead_s", doc.get("overhead_s", 300.0), 0.0, 7200.0)

    w = doc.get("weather") or {}
    if not isinstance(w, dict):
        raise PlanError(f"{path}: weather must be a mapping, got {w!r}")
    _unknown(path, "weather", w, _WEATHER_KEYS)
    temp = w.get("temperature", site.temperature)
    if isinstance(temp, dict):
        _unknown(path, "weather.temperature", temp, {"start", "end", "tau_h"})
        if "start" not in temp:
            raise PlanError(f"{path}: weather.temperature needs 'start' (C)")
        for k in ("start", "end", "tau_h"):
            if temp.get(k) is not None:
                _num(path, "weather.temperature", k, temp[k], -60.0 if k != "tau_h" else 0.0, 60.0 if k != "tau_h" else 100.0)
    else:
        _num(path, "weather", "temperature", temp, -60.0, 60.0)
    weather = WeatherModel(t0, t1, temp, _num(path, "weather", "humidity", w.get("humidity", site.humidity), 0.0, 1.0),
                           w.get("pressure"))

    tr = doc.get("truth") or {}
    if not isinstance(tr, dict):
        raise PlanError(f"{path}: truth must be a mapping, got {tr!r}")
    _unknown(path, "truth", tr, _TRUTH_KEYS)
    off = tr.get("offset_mm", [0.0, 0.0])
    if not (isinstance(off, list) and len(off) == 2):
        raise PlanError(f"{path}: truth: offset_mm must be [x, y] mm, got {off!r}")
    truth = TruthModel(
        site.scale, weather,
        initial_error_ppm=_num(path, "truth", "initial_error_ppm", tr.get("initial_error_ppm", 300.0), -1500.0, 1500.0),
        ppm_per_c=_num(path, "truth", "ppm_per_c", tr.get("ppm_per_c", 0.0), -200.0, 200.0),
        drift_ppm_per_hour=_num(path, "truth", "drift_ppm_per_hour", tr.get("drift_ppm_per_hour", 0.0), -200.0, 200.0),
        rotation_deg=_num(path, "truth", "rotation_deg", tr.get("rotation_deg", 0.0), -1.0, 1.0),
        offset_mm=[_num(path, "truth", "offset_mm", v, -1.0, 1.0) for v in off],
        centroid_noise_pix=_num(path, "truth", "centroid_noise_pix", tr.get("centroid_noise_pix", 0.05), 0.0, 5.0),
        seed=_num(path, "truth", "seed", tr.get("seed", 0), 0, 2**31 - 1, integer=True))

    robots = _robots(path, doc.get("robots") or {}, site, truth.seed)
    fvc = _fvc(path, doc.get("fvc") or {}, robots, truth.seed)
    if not isinstance(doc["fields"], list) or not doc["fields"]:
        raise PlanError(f"{path}: fields must be a non-empty list")
    base = os.path.dirname(os.path.abspath(path))
    fields, names, ids = [], set(), set()
    for i, fd in enumerate(doc["fields"]):
        fields.append(_field(path, base, i, fd, site))
        f = fields[-1]
        if f.name in names:
            raise PlanError(f"{path}: field {f.name!r}: name used twice")
        if f.field_id in ids:
            raise PlanError(f"{path}: field {f.name!r}: field_id {f.field_id} used twice")
        names.add(f.name)
        ids.add(f.field_id)
    plan = Plan(path, str(doc.get("name", os.path.splitext(os.path.basename(path))[0])), site, t0, t1, float(rate),
                float(alt_lim), float(overhead), weather, truth, fields, robots, fvc)
    for f in fields:  # a field that never rises above the limit tonight is a plan error
        ts = np.arange(t0, t1 + 1, int(_SAMPLE_S * NS))
        alts = np.array([plan.altitude(f, t) for t in ts])
        if alts.max() < plan.altitude_limit:
            what = "below the horizon all night" if alts.max() < 0 else "below the altitude limit all night"
            raise PlanError(f"{path}: field {f.name!r} (ra {f.ra:g}, dec {f.dec:g}): {what} (highest "
                            f"{alts.max():.1f} deg at {hhmm(ts[alts.argmax()])} UTC; limit {plan.altitude_limit:g} deg)")
    return plan


def _field(path, base, i, fd, site):
    from ..design import read_design

    if not isinstance(fd, dict):
        raise PlanError(f"{path}: fields[{i}] must be a mapping, got {fd!r}")
    name = str(fd.get("name", f"field{i + 1}"))
    where = f"field {name!r}"
    _unknown(path, where, fd, _FIELD_KEYS)
    design = fd.get("design", "generate")
    if not isinstance(design, str) or not design:
        raise PlanError(f"{path}: {where}: design must be 'generate' or a design file, got {design!r}")
    vals = {}
    if design != "generate":
        design = design if os.path.isabs(design) else os.path.join(base, design)
        if not os.path.exists(design):
            raise PlanError(f"{path}: {where}: design file {design!r} does not exist")
        try:
            ddoc, targets, _ = read_design(design)
        except FPSError as exc:
            raise PlanError(f"{path}: {where}: design file does not load: {exc}") from None
        if get_site(ddoc["site"]).name != site.name:
            raise PlanError(f"{path}: {where}: design file {design!r} is for site {ddoc['site']}, the plan for {site.name}")
        vals = dict(field_id=int(ddoc["field_id"]), ra=float(ddoc["ra"]), dec=float(ddoc["dec"]),
                    position_angle=float(ddoc["position_angle"]))
        for k, v in vals.items():
            if k in fd and not math.isclose(float(fd[k]), v, abs_tol=1e-9):
                raise PlanError(f"{path}: {where}: {k} {fd[k]!r} differs from the design file's {v!r}")
    else:
        for k in ("field_id", "ra", "dec"):
            if k not in fd:
                raise PlanError(f"{path}: {where}: needs {k!r} (design: generate)")
        vals = dict(field_id=_num(path, where, "field_id", fd["field_id"], 0, 2**31 - 1, integer=True),
                    ra=_num(path, where, "ra", fd["ra"], 0.0, 360.0),
                    dec=_num(path, where, "dec", fd["dec"], -90.0, 90.0),
                    position_angle=_num(path, where, "position_angle", fd.get("position_angle", 0.0), -360.0, 360.0))
    for k in ("exposure_s", "n_exposures"):
        if k not in fd:
            raise PlanError(f"{path}: {where}: needs {k!r}")
    start = fd.get("start", "next")
    start = "next" if start == "next" else _time(path, where, "start", start)
    return FieldPlan(name=name, start=start, design=design,
                     exposure_s=float(_num(path, where, "exposure_s", fd["exposure_s"], 1.0, 36000.0)),
                     n_exposures=_num(path, where, "n_exposures", fd["n_exposures"], 1, 1000, integer=True),
                     design_seed=_num(path, where, "design_seed", fd.get("design_seed", 0), 0, 2**31 - 1, integer=True),
                     fill=float(_num(path, where, "fill", fd.get("fill", 1.0), 0.0, 1.0)),
                     **{k: (int(v) if k == "field_id" else float(v)) for k, v in vals.items()})
