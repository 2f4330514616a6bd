"""Benchmark of the FVC loop as the nodes run it (fps_coords.sim.fvcrun.ConfigurationRun: the robot
node's MoveLogic, the simulated FPS, the simulated FVC and the FVC node's FVCLoop, no ROS), against
the simulation's truth. Prints numbers, asserts nothing.

    .venv/bin/python bench/bench_fvc_loop.py [--site APO LCO] [--configs 20] [--turbulence-um 0 5]

Per site, turbulence setting and configuration (a seeded design, bench/bench_paths.py
``design_targets``): the planned unfold executed with the 50 um blind-move error, then the loop
until it is done (p90 <= 30 um) or gives up (2 images): blind and corrected RMS / p90 of the
assigned robots' metrology fibres (um, truth: true position minus expected, over the robots the
first image measured), images, robots not measured (dark), fiducial fit RMS, the second image's
measured p90, and the fit + correction time of FVCLoop.image (ms, wall: median / max).
Goal (issue 14): after one correction <= 5 um RMS and p90 <= 8 um, fit + correction < 100 ms.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_paths import design_targets  # noqa: E402

from fps_coords.collision import COLLISION_DEFAULTS, CollisionModel  # noqa: E402
from fps_coords.instrument import Instrument  # noqa: E402
from fps_coords.sim.fvcrun import ConfigurationRun  # noqa: E402


def rms(v):
    return float(np.sqrt(np.mean(v * v)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--site", nargs="+", default=["APO", "LCO"])
    ap.add_argument("--configs", type=int, default=20)
    ap.add_argument("--turbulence-um", type=float, nargs="+", default=[0.0, 5.0])
    ap.add_argument("--seed", type=int, default=1400)
    args = ap.parse_args(argv)
    print(f"numpy {np.__version__}, {os.cpu_count()} cpus, {args.configs} configurations per site and setting")
    print()
    print("| site | turbulence um | blind RMS / p90 um | after 1 correction RMS / p90 um (worst config) | images "
          "median / max | dark (first image) | fiducial fit RMS um | 2nd image measured p90 um | fit + correction ms "
          "median / max | wall s per configuration |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for site in args.site:
        inst = Instrument(site)
        model = CollisionModel(inst, **COLLISION_DEFAULTS)
        for turb in args.turbulence_um:
            res = []
            for c in range(args.configs):
                w0 = time.perf_counter()
                a, b, asg = design_targets(inst, np.random.default_rng([args.seed, c]))
                run = ConfigurationRun(inst, model, a, b, asg, seed=args.seed + c, turbulence_um=turb)
                images = run.run()
                seen = run.assigned & np.isfinite(images[0]["measured"]["offset_um"])
                blind, after = images[0]["true_um"][seen], images[-1]["true_um"][seen]
                if len(images) > 1:
                    # the truth after the last correction (the last image's epoch)
                    after = images[1]["true_um"][seen]
                res.append(dict(blind_rms=rms(blind), blind_p90=np.percentile(blind, 90), after_rms=rms(after),
                                after_p90=np.percentile(after, 90), images=len(images),
                                dark=images[0]["fit"]["n_dark"], fid=images[0]["fit"]["fiducial_rms_um"],
                                seen_p90=images[-1]["fit"]["p90_um"],
                                ms=[im["fit"]["compute_s"] * 1e3 for im in images], wall=time.perf_counter() - w0))
            g = {k: np.array([r[k] for r in res]) for k in res[0] if k != "ms"}
            ms = np.concatenate([r["ms"] for r in res])
            print(f"| {site} | {turb:g} | {np.sqrt(np.mean(g['blind_rms'] ** 2)):.1f} / {np.median(g['blind_p90']):.1f} | "
                  f"{np.sqrt(np.mean(g['after_rms'] ** 2)):.2f} / {np.median(g['after_p90']):.2f} "
                  f"({g['after_rms'].max():.2f} / {g['after_p90'].max():.2f}) | {np.median(g['images']):.0f} / "
                  f"{g['images'].max()} | {np.median(g['dark']):.0f} | {np.median(g['fid']):.2f} | "
                  f"{np.median(g['seen_p90']):.2f} | {np.median(ms):.1f} / {ms.max():.1f} | "
                  f"{np.median(g['wall']):.2f} |", flush=True)


if __name__ == "__main__":
    main()
