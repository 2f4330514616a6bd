"""``fps-coords``: convert a CSV target list between any two frames of the FPS stack.

    fps-coords convert targets.csv --site APO --time 2026-12-14T04:00:00 \\
        --field-ra 35.0 --field-dec 20.0 --position-angle 0 --from icrs --to positioner \\
        --stages -o out.csv

Input columns by frame (degrees, mm, pixels):

=============  =======================  ==================================================
frame          coordinate columns       extra columns (optional)
=============  =======================  ==================================================
icrs           ra, dec                  pmra, pmdec (mas/yr, pmra incl. cos dec), parallax
                                        (mas), radial_velocity (km/s), epoch (Julian year)
observed       alt, az
field          phi, theta
focal          x_focal, y_focal
wok            x_wok, y_wok
tangent        x_tangent, y_tangent
positioner     alpha, beta
guide          x_guide, y_guide
=============  =======================  ==================================================

Frames at or beyond ``tangent`` need the element: a ``positioner_id`` or ``hole_id`` column (or
``--robot``) for robots, a ``gfa_id`` column (or ``--gfa``) for guide cameras. The fibre comes
from a ``fiber`` or ``fiber_type`` column (boss / apogee / metrology) or ``--fiber``; without either
every row is converted for the boss fibre, and a note on stderr says so. Every input column is copied
to the output; the output frame's columns follow, then ``ok`` (and with ``--stages`` every frame
passed through with its own ``ok_<frame>``). Exit code 2 and a message naming the column / row
on bad input.
"""

import argparse
import contextlib
import csv
import sys

import numpy as np

from . import __version__
from .errors import FPSError
from .instrument import FRAMES, Instrument

COLUMNS = {
    "icrs": ("ra", "dec"),
    "observed": ("alt", "az"),
    "field": ("phi", "theta"),
    "focal": ("x_focal", "y_focal"),
    "wok": ("x_wok", "y_wok"),
    "tangent": ("x_tangent", "y_tangent"),
    "positioner": ("alpha", "beta"),
    "guide": ("x_guide", "y_guide"),
}
MOTION = ("pmra", "pmdec", "parallax", "radial_velocity", "epoch")


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def _read_csv(path):
    try:
        fh = sys.stdin if path == "-" else open(path, newline="", encoding="utf-8")
    except OSError as exc:
        raise CliError(f"cannot open input {path!r}: {exc.strerror}") from None
    with fh:
        rows = list(csv.reader(line for line in fh if not line.startswith("#")))
    if not rows:
        raise CliError(f"input {path!r} is empty (no header row)")
    header = [h.strip() for h in rows[0]]
    data = rows[1:]
    for i, r in enumerate(data, start=2):
        if len(r) != len(header):
            raise CliError(f"input {path!r} line {i}: expected {len(header)} fields, found {len(r)}")
    cols = {h: [r[j].strip() for r in data] for j, h in enumerate(header)}
    return header, cols


def _numeric(cols, name, path):
    out = np.empty(len(cols[name]))
    for i, v in enumerate(cols[name]):
        try:
            out[i] = float(v) if v != "" else np.nan
        except ValueError:
            raise CliError(f"input {path!r} line {i + 2}, column {name!r}: {v!r} is not a number") from None
    return out


def _fmt(v):
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (float, np.floating)):
        return "nan" if not np.isfinite(v) else repr(float(v))
    return str(v)


def convert(args):
    header, cols = _read_csv(args.input)
    n = len(next(iter(cols.values()))) if cols else 0
    for c in COLUMNS[args.from_frame]:
        if c not in cols:
            raise CliError(f"input {args.input!r} has no column {c!r} (needed for frame {args.from_frame!r}); "
                           f"columns are {header}")
    a = _numeric(cols, COLUMNS[args.from_frame][0], args.input)
    b = _numeric(cols, COLUMNS[args.from_frame][1], args.input)
    inst = Instrument(args.site, config=args.config)
    kw = {}
    if args.from_frame == "icrs" or args.to_frame == "icrs":
        for m in MOTION:
            if m in cols:
                kw[m] = _numeric(cols, m, args.input)
                if m == "epoch":
                    kw[m] = np.where(np.isnan(kw[m]), 2000.0, kw[m])
                else:
                    kw[m] = np.nan_to_num(kw[m], nan=0.0)
    frames = (args.from_frame, args.to_frame)
    lo, hi = sorted(FRAMES.index(f) for f in frames)
    what = f"converting {args.from_frame} -> {args.to_frame}"

    def robots():
        if args.robot is not None:
            return np.full(n, args.robot, object)
        if "positioner_id" in cols:
            return _numeric(cols, "positioner_id", args.input).astype(int)
        if "hole_id" in cols:
            return np.array(cols["hole_id"], dtype=object)
        return None

    def gfas():
        if args.gfa is not None:
            return np.full(n, args.gfa, int)
        return _numeric(cols, "gfa_id", args.input).astype(int) if "gfa_id" in cols else None

    if "guide" in frames:  # a guide camera's frame: only a GFA will do
        gfa = gfas()
        if gfa is None:
            raise CliError(f"{what} needs the guide camera of each row: a 'gfa_id' column or --gfa N "
                           f"(input {args.input!r} has columns {header})")
        kw["gfa"] = gfa
    elif "positioner" in frames:  # a robot's joint angles: only a robot will do
        robot = robots()
        if robot is None:
            raise CliError(f"{what} needs the robot of each row: a 'positioner_id' (or 'hole_id') column or "
                           f"--robot ID (input {args.input!r} has columns {header})")
        kw["robot"] = robot
    elif args.gfa is not None or "gfa_id" in cols:
        kw["gfa"] = gfas()
    elif robots() is not None:
        kw["robot"] = robots()
    elif hi >= FRAMES.index("tangent"):
        raise CliError(f"{what} needs the element whose tangent frame it is: a 'positioner_id' (or 'hole_id') "
                       f"column or --robot ID for a robot, a 'gfa_id' column or --gfa N for a guide camera "
                       f"(input {args.input!r} has columns {header})")
    fiber_col = next((c for c in ("fiber", "fiber_type") if c in cols), None)
    fiber = np.array(cols[fiber_col]) if fiber_col and args.fiber is None else (args.fiber or "boss")
    # the fibre sets the wavelength (refraction, field <-> focal) and the fibre's place on the robot
    fiber_matters = "gfa" not in kw and ("positioner" in frames or (args.wavelength is None
                                                                     and lo < FRAMES.index("focal")))
    if fiber_matters and fiber_col is None and args.fiber is None:
        print(f"fps-coords: input {args.input!r} has no 'fiber_type' (or 'fiber') column and no --fiber was given: "
              f"every row is converted for the boss fibre", file=sys.stderr)
    if lo < FRAMES.index("field") or (lo <= FRAMES.index("focal") and hi >= FRAMES.index("wok")):
        if args.field_ra is None or args.field_dec is None or args.time is None:
            raise CliError(f"{what} needs the pointing: --field-ra, --field-dec and --time "
                           f"(and --position-angle, default 0)")
    obs = None
    if args.field_ra is not None or args.field_dec is not None:
        if args.field_ra is None or args.field_dec is None or args.time is None:
            raise CliError("--field-ra, --field-dec and --time go together")
        obs = inst.observation(ra=args.field_ra, dec=args.field_dec, position_angle=args.position_angle,
                               time=args.time, scale=args.scale, temperature=args.temperature,
                               pressure=args.pressure, humidity=args.humidity)
    out_a, out_b, ok, stages = inst.convert(
        a, b, from_frame=args.from_frame, to_frame=args.to_frame, observation=obs, fiber=fiber,
        wavelength=args.wavelength, intermediate=True, **kw)
    out_header = list(header)
    out_cols = {h: cols[h] for h in header}
    frames = list(stages) if args.stages else [args.to_frame]
    for fr in frames:
        if fr == args.from_frame:
            continue
        fa, fb, fok = stages[fr]
        ca, cb = COLUMNS[fr]
        for name, vals in ((ca, fa), (cb, fb)) + (((f"ok_{fr}", fok),) if args.stages else ()):
            if name in out_cols:
                name = f"{name}_out"
            out_header.append(name)
            out_cols[name] = [_fmt(v) for v in np.broadcast_to(vals, (n,))]
    out_header.append("ok")
    out_cols["ok"] = [_fmt(v) for v in np.broadcast_to(ok, (n,))]
    fh = sys.stdout if args.output in (None, "-") else open(args.output, "w", newline="", encoding="utf-8")
    with fh if fh is not sys.stdout else contextlib.nullcontext(fh):
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(out_header)
        for i in range(n):
            w.writerow([out_cols[h][i] for h in out_header])
    if args.output not in (None, "-"):
        print(f"fps-coords: {n} rows {args.from_frame} -> {args.to_frame}, {int(np.sum(ok))} ok, "
              f"{n - int(np.sum(ok))} flagged; wrote {args.output}", file=sys.stderr)
    return 0


def design(args):
    from .design import generate_design, write_design

    inst = Instrument(args.site, config=args.config)
    obs = inst.observation(ra=args.field_ra, dec=args.field_dec, position_angle=args.position_angle, time=args.time)
    if obs.boresight.alt <= 0:
        raise CliError(f"field ({args.field_ra}, {args.field_dec}) is below the horizon at {args.time} "
                       f"(alt {obs.boresight.alt:.1f} deg)")
    targets, guide = generate_design(inst, obs, seed=args.seed, fill=args.fill)
    path = write_design(args.output, args.name, site=inst.site.name, field_id=args.field_id, design_id=args.design_id,
                        ra=args.field_ra, dec=args.field_dec, position_angle=args.position_angle, time=args.time,
                        targets=targets, guide_stars=guide)
    print(f"fps-coords: design {args.name}: {len(targets)} targets, {len(guide)} guide stars; wrote {path}",
          file=sys.stderr)
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="fps-coords", description=__doc__.split("\n\n")[0])
    p.add_argument("--version", action="version", version=f"fps_coords {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("convert", help="convert a CSV target list between two frames")
    c.add_argument("input", help="input CSV ('-' for stdin)")
    c.add_argument("-o", "--output", help="output CSV (default stdout)")
    c.add_argument("--site", required=True, help="APO or LCO")
    c.add_argument("--from", dest="from_frame", required=True, choices=FRAMES)
    c.add_argument("--to", dest="to_frame", required=True, choices=FRAMES)
    c.add_argument("--time", help="observation time, UTC (ISO-8601 or Julian Date)")
    c.add_argument("--field-ra", type=float, help="field centre RA, deg ICRS")
    c.add_argument("--field-dec", type=float, help="field centre Dec, deg ICRS")
    c.add_argument("--position-angle", type=float, default=0.0, help="deg, North through East to wok +y")
    c.add_argument("--scale", type=float, help="focal -> wok scale (default: the site's)")
    c.add_argument("--wavelength", help="boss / apogee / gfa or um (default: from the fibre)")
    c.add_argument("--fiber", choices=("boss", "apogee", "metrology"),
                   help="fibre for every row (default: the 'fiber_type' or 'fiber' column, else boss, said on stderr)")
    c.add_argument("--robot", help="positioner id or hole id for every row")
    c.add_argument("--gfa", type=int, help="GFA id (1-6) for every row")
    c.add_argument("--temperature", type=float, help="C (default: the site's)")
    c.add_argument("--pressure", type=float, help="hPa (default: barometric formula)")
    c.add_argument("--humidity", type=float, help="relative, 0-1")
    c.add_argument("--config", help="configuration folder (default: the shipped config/)")
    c.add_argument("--stages", action="store_true", help="write every intermediate frame too")
    c.set_defaults(func=convert)
    d = sub.add_parser("design", help="generate a design (targets in patrol zones, guide stars on the GFAs)")
    d.add_argument("--site", required=True, help="APO or LCO")
    d.add_argument("--field-ra", type=float, required=True, help="field centre RA, deg ICRS")
    d.add_argument("--field-dec", type=float, required=True, help="field centre Dec, deg ICRS")
    d.add_argument("--position-angle", type=float, default=0.0, help="deg")
    d.add_argument("--time", required=True, help="UTC time the design is made for")
    d.add_argument("--field-id", type=int, default=1)
    d.add_argument("--design-id", type=int, default=1)
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--fill", type=float, default=1.0, help="fraction of robots given a target")
    d.add_argument("--name", default="design", help="file name stem")
    d.add_argument("--config", help="configuration folder")
    d.add_argument("-o", "--output", default=".", help="output folder")
    d.set_defaults(func=design)
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    if getattr(args, "robot", None) is not None and args.robot.isdigit():
        args.robot = int(args.robot)
    try:
        return args.func(args)
    except (CliError, FPSError) as exc:
        print(f"fps-coords: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
