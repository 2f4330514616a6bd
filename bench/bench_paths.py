"""Benchmark of the whole-wok path planner (fps_coords.paths) on the real woks: prints numbers,
asserts nothing.

    .venv/bin/python bench/bench_paths.py [--site APO LCO] [--designs 20] [--fill 1.0] [--step 3]
        [--margin 0.5] [--retries 1] [--verbose]

For each site, ``--designs`` seeded designs are made the way ``fps_coords.design`` makes them
(every robot's fibre uniform over its patrol annulus, APOGEE on 40 % of the APOGEE holes,
collisions with a 0.1 mm margin redrawn up to 30 times, then resolved), except that robots
without a target sit at the planner's fold (alpha 10 / beta 170) instead of alpha 0 / beta 180.
Each design is planned fold -> configuration (:func:`fps_coords.paths.plan_paths`) and its
reverse (configuration -> fold, the time-reversed plan), and the reverse is re-verified on its
own. Printed per site: plan time (median / max, wall s, one process), move duration (s),
robots deadlocked / left folded (median / max per design; those parked with beta folded at
another alpha, counted in both, in total), % of the assigned robots reaching
their targets (median / min), the closest clearance along the executed path (mm, min), and
whether every plan was proven clean. Goal (issue 13): < 1 s per plan on the 2-core machine,
>= 99 % of the assigned robots reaching their targets.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from fps_coords.collision import COLLISION_DEFAULTS, CollisionModel  # noqa: E402
from fps_coords.design import default_collision_model, draw_configuration  # noqa: E402
from fps_coords.instrument import Instrument  # noqa: E402
from fps_coords.paths import FOLD_ALPHA, FOLD_BETA, PathStatus, plan_paths, verify_path  # noqa: E402


def design_targets(inst, rng, *, fill=1.0, apogee_fraction=0.4, redraws=30, margin=0.1):
    """(alpha, beta, assigned) of a seeded design, drawn as fps_coords.design.generate_design
    draws its robots and poses (:func:`fps_coords.design.draw_configuration`), with the unassigned
    robots at the planner's fold."""
    gen = default_collision_model(inst, margin=margin, fallback_alpha=FOLD_ALPHA, fallback_beta=FOLD_BETA)
    chosen, _, alpha, beta = draw_configuration(inst, rng, fill=fill, apogee_fraction=apogee_fraction,
                                                model=gen, redraws=redraws)
    n = len(inst.robots)
    a, b = np.full(n, FOLD_ALPHA), np.full(n, FOLD_BETA)
    a[chosen], b[chosen] = alpha, beta
    assigned = np.zeros(n, bool)
    assigned[chosen] = True
    return a, b, assigned


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--site", nargs="+", default=["APO", "LCO"])
    ap.add_argument("--designs", type=int, default=20)
    ap.add_argument("--fill", type=float, default=1.0)
    ap.add_argument("--step", type=float, default=None, help="planner angular step (deg)")
    ap.add_argument("--margin", type=float, default=None, help="planner margin (mm)")
    ap.add_argument("--retries", type=int, default=None, help="planner retries before leaving robots folded")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    kw = {k: v for k, v in (("step", args.step), ("margin", args.margin), ("retries", args.retries))
          if v is not None}
    print(f"numpy {np.__version__}, {os.cpu_count()} cpus, {args.designs} designs per site, fill {args.fill}, "
          f"planner options {kw or 'default'}")
    rows = []
    for site in args.site:
        inst = Instrument(site)
        model = CollisionModel(inst, **COLLISION_DEFAULTS)
        plan_paths(model, np.full(model.n_robots, FOLD_ALPHA), np.full(model.n_robots, FOLD_BETA))  # warm-up
        times, cpus, durs, dead, left, frac, clr, clean, rclean, att, parked = ([] for _ in range(11))
        for d in range(args.designs):
            rng = np.random.default_rng([args.seed, d])
            ta, tb, asg = design_targets(inst, rng, fill=args.fill)
            t0, c0 = time.perf_counter(), time.process_time()
            plan = plan_paths(model, ta, tb, **kw)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            back = plan.reversed()
            chk = verify_path(model, back.time, back.alpha, back.beta)
            st = plan.status
            n_asg = int(asg.sum())
            reached = int((plan.reached & asg).sum())
            durs.append(plan.duration)
            dead.append(int((st == PathStatus.DEADLOCKED).sum()))
            left.append(int((st == PathStatus.LEFT_FOLDED).sum()))
            frac.append(100.0 * reached / max(n_asg, 1))
            clr.append(plan.min_clearance)
            clean.append(plan.clean)
            rclean.append(chk.clean)
            att.append(plan.attempts)
            parked.append(sum("parked folded" in str(r) for r in plan.reason))
            if args.verbose:
                print(f"  {site} design {d}: {times[-1]:.2f} s (cpu {cpus[-1]:.2f} s), {plan.attempts} searches, "
                      f"move {plan.duration:.1f} s, "
                      f"{n_asg} assigned, {reached} reached ({frac[-1]:.1f} %), deadlocked {dead[-1]}, left folded "
                      f"{left[-1]} ({parked[-1]} parked), min clearance {plan.min_clearance:.3f} mm, "
                      f"clean {plan.clean}/{chk.clean}")
        wall = f"{np.median(times):.2f} / {np.max(times):.2f} (cpu {np.median(cpus):.2f} / {np.max(cpus):.2f})"
        rows.append((site, wall, None, np.median(durs), np.max(durs), np.median(dead),
                     np.max(dead), np.median(left), np.max(left), np.median(frac), np.min(frac),
                     float(np.mean(np.array(frac) >= 99.0)) * 100, np.min(clr), all(clean) and all(rclean),
                     np.median(att), int(np.sum(parked))))
    print()
    print("| site | plan s wall (cpu) median / max | move s (median / max) | deadlocked (median / max) | left folded "
          "(median / max) | % assigned reached (median / min) | designs >= 99 % | closest clearance mm | "
          "all clean (both ways) | searches (median) | parked (total) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[3]:.1f} / {r[4]:.1f} | {r[5]:.0f} / {r[6]:.0f} | "
              f"{r[7]:.0f} / {r[8]:.0f} | {r[9]:.2f} / {r[10]:.2f} | {r[11]:.0f} % | {r[12]:.3f} | {r[13]} | "
              f"{r[14]:.0f} | {r[15]} |")


if __name__ == "__main__":
    main()
