"""Pictures of a whole night: read the log, draw the night figure, write the HTML report.

    .venv/bin/python bench/bench_plot.py [--hours 10] [--rate 1] [--fields 10] [--log night.mcap]

Without ``--log`` a synthetic night (fps_coords.plot.synth: every suite topic at ``--rate`` Hz,
500 robots, 26 guide stars) is written first. Prints wall times (best of ``--repeat``).
"""

import argparse
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def best(fn, repeat):
    out, times = None, []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, min(times)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hours", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=1.0)
    p.add_argument("--fields", type=int, default=10)
    p.add_argument("--log")
    p.add_argument("--repeat", type=int, default=1)
    opts = p.parse_args(argv)
    from fps_coords.plot.logdata import read_night, scene_from_log
    from fps_coords.plot.night import draw_night
    from fps_coords.plot.report import write_report
    from fps_coords.plot.wok import draw_wok, save

    tmp = tempfile.mkdtemp(prefix="bench-plot-")
    log = opts.log
    if log is None:
        from fps_coords.plot.synth import write_synthetic_night

        log = os.path.join(tmp, "night.mcap")
        t = time.perf_counter()
        write_synthetic_night(log, hours=opts.hours, rate_hz=opts.rate, n_fields=opts.fields)
        print(f"synthetic log: {opts.hours} h at {opts.rate} Hz, {opts.fields} fields, "
              f"{os.path.getsize(log) / 1e6:.1f} MB, written in {time.perf_counter() - t:.1f} s")
    from fps_coords.log.reader import LogReader

    with LogReader(log) as r:
        n = sum(t.count for t in r.topics())
    print(f"log {log}: {n} messages")
    night, t_read = best(lambda: read_night(log), opts.repeat)
    print(f"read_night (one pass, snapshots):  {t_read:6.2f} s")
    _, t_nread = best(lambda: read_night(log, snapshots=False), opts.repeat)
    print(f"read_night (no snapshots):         {t_nread:6.2f} s")
    _, t_night = best(lambda: save(draw_night(night), os.path.join(tmp, "night.png")), opts.repeat)
    print(f"night figure -> PNG:               {t_night:6.2f} s")
    fid = night.field_ids()[len(night.field_ids()) // 2]
    _, t_wok = best(lambda: save(draw_wok(scene_from_log(log, field_id=fid)), os.path.join(tmp, "wok.png")),
                    opts.repeat)
    print(f"fps-plot wok --field (read + PNG): {t_wok:6.2f} s")
    out = os.path.join(tmp, "night.html")
    _, t_rep = best(lambda: write_report(log, out), opts.repeat)
    print(f"fps-report ({len(night.field_ids())} fields, {os.path.getsize(out) / 1e6:.1f} MB HTML): {t_rep:6.2f} s")


if __name__ == "__main__":
    main()
