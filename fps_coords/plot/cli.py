"""``fps-plot`` and ``fps-report`` (also ``python -m fps_coords.plot wok|night|report ...``).

    fps-plot wok --design config/examples/apo_example.yaml [--time 2026-12-14T04:00:00] -o wok.png
    fps-plot wok --log night.mcap [--time 2026-12-14T04:00:00 | --field 1001] -o wok.svg
    fps-plot night night.mcap [--field 1001] -o night.png
    fps-plot move --log night.mcap --field 1001 [--fold] [-o move.png] [--gif move.gif] [--frames 8]
    fps-plot fvc --log night.mcap --field 1001 [--iteration K] [-o fvc.png]
    fps-report night.mcap [-o night.html]

``move`` draws the unfold (``--fold``: the fold) of a field from /fps/robot/trajectory,
/fps/robot/moves and /fps/robot/joint_states (fps_coords.plot.move): a strip of ``--frames`` wok
panels (``-o``, .png / .svg; default move.png unless only ``--gif`` is given) and/or an animated
GIF (``--gif``; .mp4 only with ffmpeg). It prints the files written, one a line.

``fvc`` draws the FVC loop of a field's configuration from /fps/fvc/fit, /fps/fvc/measured (and
/fps/sim/fvc, the simulator's truth) (fps_coords.plot.fvc): one wok panel per image (``--iteration
K``: only that one) with the robots' residuals as arrows (measured - expected, magnified, a key in
um), dark / ambiguous / not-corrected robots marked, each title giving the image's RMS / p90 --
the night summary's numbers. It prints the file written.

Exit status: 0 written; 2 bad input: a log without the topics the picture needs (the message names
them and lists what the log has), an unreadable log or design, a bad time or output name, a field
without that move (the message lists the log's moves), a field without FVC images or without
that iteration (the message lists the log's fields with FVC data / the field's iterations).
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


def _cmd_move(opts):
    from .move import check_animation_path, describe_moves, draw_move, read_moves, select_move, write_gif
    from .wok import save

    if opts.frames < 1 or opts.frames > 48:
        raise _Usage(f"move: --frames must be 1 to 48, got {opts.frames}")
    output = opts.output if opts.output is not None or opts.gif is not None else "move.png"
    if output is not None:
        _out(output)
    if opts.gif is not None:
        from ..errors import FPSError

        try:
            check_animation_path(opts.gif)  # before the log is read
        except FPSError as exc:
            raise _Usage(f"move: {exc}") from None
    unfold = not opts.fold
    moves = read_moves(opts.log, field_id=opts.field, unfold=unfold)
    pick = select_move(moves, opts.field, unfold)
    if pick is None:
        every = read_moves(opts.log, joint_states=False)
        kind = "unfold" if unfold else "fold"
        other = [m for m in every if m.field_id == opts.field]
        hint = f" (it has a {other[0].kind}: {'drop' if opts.fold else 'add'} --fold)" if other else ""
        raise _Usage(f"move: field {opts.field} has no {kind} in {opts.log}{hint}; the log's moves: "
                     f"{describe_moves(every)}")
    move, n, index = pick
    from ..instrument import Instrument

    inst = Instrument(move.site)
    written = []
    if output is not None:
        save(draw_move(move, inst, frames=opts.frames, dpi=opts.dpi, n_moves=n, index=index), output, dpi=opts.dpi)
        written.append(output)
    if opts.gif is not None:
        write_gif(move, opts.gif, inst, n_moves=n, index=index)
        written.append(opts.gif)
    return "\n".join(written)


def _cmd_fvc(opts):
    from .fvc import NoFVCImages, draw_fvc, read_fvc, select_images
    from .wok import save

    _out(opts.output)
    if opts.arrow_scale is not None and not opts.arrow_scale > 0:
        raise _Usage(f"fvc: --arrow-scale must be > 0 mm per um, got {opts.arrow_scale}")
    log = read_fvc(opts.log, field_id=opts.field)
    try:
        images, every = select_images(log, opts.field, opts.iteration)
    except NoFVCImages as exc:
        raise _Usage(f"fvc: {exc}") from None
    from ..instrument import Instrument

    fig = draw_fvc(images, Instrument(log.site), every=every, arrow_scale=opts.arrow_scale, dpi=opts.dpi,
                   n_configs=len(log.configurations(opts.field)))
    save(fig, opts.output, dpi=opts.dpi)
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
    m = sub.add_parser("move", help="a field's robot move of a log: frame strip and / or animated GIF")
    m.add_argument("--log", required=True, help="MCAP log with /fps/robot/trajectory (and /fps/robot/moves)")
    m.add_argument("--field", type=int, required=True, help="field id of the move")
    m.add_argument("--fold", action="store_true", help="the fold after the field (default: the unfold to it)")
    m.add_argument("-o", "--output", help="frame strip file.png or file.svg (default move.png, none with only --gif)")
    m.add_argument("--gif", help="animated file.gif of the move (.mp4 needs ffmpeg)")
    m.add_argument("--frames", type=int, default=8, help="panels of the frame strip (default 8)")
    m.add_argument("--dpi", type=int, default=100)
    m.set_defaults(run=_cmd_move)
    v = sub.add_parser("fvc", help="a field's FVC loop of a log: the robots' residuals in the wok, per image")
    v.add_argument("--log", required=True, help="MCAP log with /fps/fvc/fit and /fps/fvc/measured")
    v.add_argument("--field", type=int, required=True, help="field id")
    v.add_argument("--iteration", type=int, help="only this image (0: after the blind move, k: after correction k)")
    v.add_argument("-o", "--output", default="fvc.png", help="file.png or file.svg (default fvc.png)")
    v.add_argument("--arrow-scale", type=float, help="mm of arrow per um of residual (default: the largest "
                   "image p90 drawn as 18 mm)")
    v.add_argument("--dpi", type=int, default=100)
    v.set_defaults(run=_cmd_fvc)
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
