"""Throughput of the library: ICRS -> wok and wok -> positioner (alpha, beta) at N = 500 .. 10^6.

Prints targets per second, wall time and peak traced memory for each N, and the same sky
stage done the naive way (one erfa.atco13 call per target) so the ratio is visible. The naive
way is timed on up to 10^4 targets; its cost per target is constant, so larger N are
extrapolated (marked "~").

    .venv/bin/python bench/bench_library.py [--sizes 500 10000 100000 1000000] [--site APO]
"""

import argparse
import time
import tracemalloc

import erfa
import numpy as np

from fps_coords import Instrument
from fps_coords.iers import earth_orientation
from fps_coords.positioner import tangent_to_positioner
from fps_coords.tangent import wok_to_tangent

D2R = np.pi / 180


def _timed(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return best, peak, out


def naive_sky(inst, obs, ra, dec):
    s = inst.site
    dut1, xp, yp = earth_orientation(*obs.utc)
    out = np.empty((2, len(ra)))
    for i in range(len(ra)):
        aob, zob, *_ = erfa.atco13(ra[i] * D2R, dec[i] * D2R, 0.0, 0.0, 0.0, 0.0, obs.utc[0], obs.utc[1], dut1,
                                   s.longitude * D2R, s.latitude * D2R, s.elevation, xp / 3600 * D2R,
                                   yp / 3600 * D2R, obs.pressure, obs.temperature, obs.humidity, 0.54)
        out[:, i] = aob, zob
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[500, 10_000, 100_000, 1_000_000])
    p.add_argument("--site", default="APO")
    p.add_argument("--naive-max", type=int, default=10_000)
    args = p.parse_args(argv)
    inst = Instrument(args.site)
    obs = inst.observation(ra=35.0, dec=20.0, position_angle=12.0, time="2026-12-14T04:00:00")
    rng = np.random.default_rng(0)
    r = inst.robots
    print(f"site {args.site}; times are the best of 3 runs; memory = tracemalloc peak of one run")
    print(f"{'N':>9} | {'ICRS->wok s':>11} {'targets/s':>11} {'peak MB':>8} | {'naive atco13 s':>14} {'ratio':>6} |"
          f" {'wok->alpha/beta s':>17} {'targets/s':>11} {'peak MB':>8}")
    naive_per = None
    for n in args.sizes:
        ra = 35.0 + rng.uniform(-1.4, 1.4, n) / np.cos(20 * D2R)
        dec = 20.0 + rng.uniform(-1.4, 1.4, n)
        t_sky, m_sky, _ = _timed(
            lambda: inst.convert(ra, dec, from_frame="icrs", to_frame="wok", observation=obs, wavelength="boss"),
            3 if n <= 100_000 else 2)
        if n <= args.naive_max:
            t0 = time.perf_counter()
            naive_sky(inst, obs, ra, dec)
            t_naive = time.perf_counter() - t0
            naive_per = t_naive / n
            naive = f"{t_naive:14.3f}"
        else:
            t_naive = naive_per * n
            naive = f"~{t_naive:13.1f}"
        # wok -> positioner: every target assigned to a robot (cycled), its own metrology
        idx = np.arange(n) % len(r)
        f = r.fibers["boss"][idx]
        origin, xh, yh, off = r.origin[idx], r.x_hat[idx], r.y_hat[idx], r.offset[idx]
        la, ao, bo = r.alpha_length[idx], r.alpha_offset[idx], r.beta_offset[idx]
        # place points inside each robot's patrol zone so IK does real work
        rad = rng.uniform(8, 21, n)
        ang = rng.uniform(0, 2 * np.pi, n)
        px, py = origin[:, 0] + rad * np.cos(ang), origin[:, 1] + rad * np.sin(ang)

        def wok_to_pos():
            x, y, _ = wok_to_tangent(px, py, origin=origin, x_hat=xh, y_hat=yh, offset=off)
            return tangent_to_positioner(x, y, alpha_length=la, fiber_x=f[:, 0], fiber_y=f[:, 1], alpha_offset=ao,
                                         beta_offset=bo)

        t_pos, m_pos, (al, be, reach) = _timed(wok_to_pos, 3)
        print(f"{n:>9} | {t_sky:11.4f} {n / t_sky:11.3g} {m_sky / 1e6:8.1f} | {naive} {t_naive / t_sky:6.0f} |"
              f" {t_pos:17.4f} {n / t_pos:11.3g} {m_pos / 1e6:8.1f}")
    print(f"naive atco13: {naive_per * 1e6:.1f} us per target")


if __name__ == "__main__":
    main()
