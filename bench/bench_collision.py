"""Timing of the collision model (fps_coords.collision) on the real woks: prints numbers, asserts nothing.

    .venv/bin/python bench/bench_collision.py [--site APO LCO] [--repeat 2000]

Cases, per site (every configuration seeded):

* ``check folded``: all 500 robots at alpha 0 / beta 180 (no pair survives the prefilter).
* ``check design``: every robot's metrology fibre uniform over its patrol annulus (how a field
  design places targets; ~100-200 colliding pairs).
* ``check uniform``: alpha uniform in [0, 360), beta uniform in [0, 180].
* ``resolve 50``: a design with ~50 colliding pairs (a seeded subset of robots at design poses,
  the rest folded), resolved with random priorities (restore pass on).
* ``resolve design``: the full design above.
* ``clearance 1x100``: one robot, 100 candidate poses against its neighbours.
* ``clearance_each``: every robot tried alone at a candidate pose.

Goals (issue 8): a full check under 1 ms, resolving 50 conflicts under 20 ms. Median and p99 of
wall time per call (time.perf_counter_ns), after a warm-up.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from fps_coords.collision import CollisionModel  # noqa: E402
from fps_coords.design import random_poses  # noqa: E402
from fps_coords.instrument import Instrument  # noqa: E402


def timed(fn, repeat):
    for _ in range(min(20, repeat)):
        fn()
    t = np.empty(repeat)
    for k in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        t[k] = time.perf_counter_ns() - t0
    return np.median(t) / 1e3, np.percentile(t, 99) / 1e3  # us


def design_poses(inst, rng):
    n = len(inst.robots)
    alpha, beta, ok = random_poses(inst, np.arange(n), "metrology", rng)
    assert ok.all()
    return alpha, beta


def fifty_conflicts(model, alpha, beta, rng, target=50):
    """Folded wok with a growing seeded subset of robots at their design poses, stopped at the first
    subset with >= ``target`` colliding pairs."""
    n = model.n_robots
    order = rng.permutation(n)
    a = np.zeros(n)
    b = np.full(n, 180.0)
    for k in order:
        a[k], b[k] = alpha[k], beta[k]
        rep = model.check(a, b)
        if rep.n_conflicts >= target:
            return a, b, rep.n_conflicts
    raise RuntimeError("never reached the target number of conflicts")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--site", nargs="+", default=["APO", "LCO"])
    ap.add_argument("--repeat", type=int, default=2000, help="calls per check case (resolve: a fifth)")
    args = ap.parse_args(argv)
    print(f"numpy {np.__version__}, {os.cpu_count()} cpus; times per call in us (median / p99)")
    for site in args.site:
        inst = Instrument(site)
        t0 = time.perf_counter()
        model = CollisionModel(inst)
        build = (time.perf_counter() - t0) * 1e3
        print(f"\n{site}: {model!r}; built in {build:.1f} ms")
        rng = np.random.default_rng(2026)
        n = model.n_robots
        da, db = design_poses(inst, rng)
        ua, ub = rng.uniform(0, 360, n), rng.uniform(0, 180, n)
        fa, fb, nconf = fifty_conflicts(model, da, db, rng)
        priority = rng.integers(1, 6, n).astype(float)
        rep_design = model.check(da, db)
        rep_uniform = model.check(ua, ub)
        res50 = model.resolve(fa, fb, priority=priority)
        resd = model.resolve(da, db, priority=priority)
        ca, cb = rng.uniform(0, 360, 100), rng.uniform(0, 180, 100)
        cases = [
            ("check folded", lambda: model.check(0.0, 180.0), args.repeat, "0 conflicts"),
            ("check design", lambda: model.check(da, db), args.repeat, f"{rep_design.n_conflicts} conflicts"),
            ("check uniform", lambda: model.check(ua, ub), args.repeat, f"{rep_uniform.n_conflicts} conflicts"),
            ("resolve 50", lambda: model.resolve(fa, fb, priority=priority), max(1, args.repeat // 5),
             f"{nconf} conflicts -> {res50.moved.sum()} moved, clean={res50.clean}, {res50.rounds} checks"),
            ("resolve design", lambda: model.resolve(da, db, priority=priority), max(1, args.repeat // 5),
             f"{rep_design.n_conflicts} conflicts -> {resd.moved.sum()} moved, clean={resd.clean}, "
             f"{resd.rounds} checks"),
            ("clearance 1x100", lambda: model.clearance(da, db, 250, ca, cb), args.repeat, ""),
            ("clearance_each", lambda: model.clearance_each(fa, fb, da, db), args.repeat, f"{n} robots"),
        ]
        for name, fn, rep, note in cases:
            med, p99 = timed(fn, rep)
            print(f"  {name:16s} {med:9.1f} / {p99:9.1f}   x{rep:<5d} {note}")


if __name__ == "__main__":
    main()
