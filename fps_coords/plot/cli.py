"""``fps-plot`` and ``fps-report`` (also ``python -m fps_coords.plot wok|night|report ...``).

    fps-plot wok --design config/examples/apo_example.yaml [--time 2026-12-14T04:00:00] -o wok.png
    fps-plot wok --log night.mcap [--time 2026-12-14T04:00:00 | --field 1001] -o wok.svg
    fps-plot night night.mcap [--field 1001] -o night.png
    fps-report night.mcap [-o night.html]

Exit status: 0 written; 2 bad input: a log without the topics the picture needs (the message names
them and lists what the log has), an unreadable log or design, a bad time or output name.
"""

import argparse
import os
import sys


def _time_ns(text):
    from ..times import jd_to_unix_ns, utc_jd

    return jd_to_unix_ns(*utc_jd(text))


def _out(path):
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".png", ".svg"):
        raise _Usage(f"output {path!r}: use a .png or .svg file name")
    return path


def _cmd_wok(opts):
    from .wok import draw_wok, save

    _out(opts.output)
    if (opts.log is None) == (opts.design is None):
        raise _Usage("wok: give exactly one of --log LOG or --design DESIGN")
    if opts.design is not None:
        if opts.field is not None:
            raise _Usage("wok: --field chooses a field of a log; a design is one field")
        from .scene import scene_from_design

        scene = scene_from_design(opts.design, opts.time, scale=opts.scale, collisions=not opts.no_collisions)
    else:
        from .logdata import scene_from_log

        if opts.time is not None and opts.field is not None:
            raise _Usage("wok: give --time or --field, not both")
        scene = scene_from_log(opts.log, time_ns=_time_ns(opts.time) if opts.time else None, field_id=opts.field)
    save(draw_wok(scene), _out(opts.output), dpi=opts.dpi)
    return opts.output


def _cmd_night(opts):
    from .logdata import read_night
    from .night import draw_night
    from .wok import save

    _out(opts.output)
    night = read_night(opts.log, snapshots=False)
    if opts.field is not None and opts.field not in night.field_ids():
        raise _Usage(f"night: field {opts.field} is not in {opts.log} (fields {night.field_ids()})")
    save(draw_night(night, opts.field), _out(opts.output), dpi=opts.dpi)
    return opts.output


def _cmd_report(opts):
    from .report import write_report

    out = opts.output or os.path.splitext(opts.log)[0] + ".html"
    return write_report(opts.log, out, wok_per_field=not opts.no_wok)


class _Usage(Exception):
    pass


def _parser():
    p = argparse.ArgumentParser(prog="fps-plot", description="Pictures of the FPS wok and of a night's log.")
    sub = p.add_subparsers(dest="command", required=True)
    w = sub.add_parser("wok", help="the wok to scale at a time / field of a log, or from a design and a time")
    w.add_argument("--log", help="MCAP log of the node suite")
    w.add_argument("--design", help="design YAML (no log needed)")
    w.add_argument("--time", help="UTC time (ISO 8601 or JD); default: the design's time / the log's last status")
    w.add_argument("--field", type=int, help="field id of the log (its first robot status)")
    w.add_argument("--scale", type=float, help="focal-plane -> wok scale for a design (default: the site's)")
    w.add_argument("--no-collisions", action="store_true", help="design: no collision check of the robot angles")
    w.add_argument("-o", "--output", required=True, help="file.png or file.svg")
    w.add_argument("--dpi", type=int, default=100)
    w.set_defaults(run=_cmd_wok)
    n = sub.add_parser("night", help="time plots of a night's log")
    n.add_argument("log")
    n.add_argument("--field", type=int, help="only this field")
    n.add_argument("-o", "--output", required=True, help="file.png or file.svg")
    n.add_argument("--dpi", type=int, default=100)
    n.set_defaults(run=_cmd_night)
    r = sub.add_parser("report", help="one self-contained HTML page of a night's log")
    _report_args(r)
    return p


def _report_args(r):
    r.add_argument("log")
    r.add_argument("-o", "--output", help="HTML file (default: the log's name with .html)")
    r.add_argument("--no-wok", action="store_true", help="no wok picture per field")
    r.set_defaults(run=_cmd_report)


def _run(opts, prog):
    from ..errors import FPSError

    try:
        out = opts.run(opts)
    except _Usage as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except FPSError as exc:  # MissingTopics, LogError, ConfigurationError, ...
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    print(out)
    return 0


def main(argv=None):
    """``fps-plot``."""
    opts = _parser().parse_args(argv)
    return _run(opts, "fps-plot")


def report_main(argv=None):
    """``fps-report LOG [-o HTML]``."""
    p = argparse.ArgumentParser(prog="fps-report", description="One self-contained HTML page of a night's log.")
    _report_args(p)
    return _run(p.parse_args(argv), "fps-report")


if __name__ == "__main__":
    sys.exit(main())
