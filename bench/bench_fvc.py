"""Benchmark of the FVC loop (fps_coords.fvc) against the simulation's truth: prints numbers,
asserts nothing.

    .venv/bin/python bench/bench_fvc.py [--site APO LCO] [--configs 20] [--turbulence-um 5]
        [--exec-um 2.5] [--exec-frac 0] [--fill 1.0] [--verbose]

For each site and configuration (a seeded design: bench/bench_paths.py ``design_targets``, every
robot's fibre uniform over its patrol annulus, unassigned robots at the fold 10 / 170):

1. **Blind move**: every assigned robot lands off its target by random (alpha, beta) errors of
   50 um RMS at the metrology fibre (:func:`fps_coords.sim.fvc.angle_errors`, as
   ``SimulatedFPS``); unassigned robots stay at the fold, exactly where they are known to be.
2. **FVC image** (:class:`fps_coords.sim.fvc.SimulatedFVC`, defaults: 0.12 mm/px, 0.2 % scale and
   0.1 deg rotation off nominal, ~0.2 mm ZB distortion at the edge, 0.3 mm flexure shift, 3 um
   centroid noise, 1 % dark metrology fibres, 3 spurious spots), turbulence off, then on
   (``--turbulence-um`` 2-D RMS, 100 mm correlation length, new every image), without and with
   its removal.
3. **Fit + correction** (timed): :func:`fps_coords.fvc.measure` from the nominal camera; with
   turbulence removal, :func:`fps_coords.fvc.remove_turbulence` (Gaussian process), the fiducials
   and the robots that did not move (unassigned, at the fold) as references; then
   :func:`fps_coords.fvc.correct` (gain 1, +-15 deg, 5 um dead band) of the assigned robots.
4. **Correction move**: each corrected robot moves by the correction from where it really is,
   with a fresh execution error of ``--exec-um`` RMS at the fibre (2.5 um) plus ``--exec-frac``
   of the correction's size (0 by default; 0.1 = 10 % of it).
5. **Second image** through the last fit; its measured p90 is what the loop would see.

Printed per site and turbulence setting: blind RMS / p90 and after-one-correction RMS / p90 (um,
truth: true metrology-fibre position minus its expected wok position; the science (BOSS) fibre
after the correction too) over the assigned robots that the first image measured (the dark ones
are counted apart; a robot whose corrected alpha would fall below 0 -- a target within the blind
error of the alpha stop -- stays at the stop and is counted), the fiducial fit RMS of the first
image, dark robots per image, the second image's measured p90, and the fit + correction time (ms,
wall and process CPU, median / max: the wall time on a loaded 2-core machine varies a lot).
Goal (issue 14): <= 5 um RMS and p90 <= 8 um after one correction, fit + correction < 100 ms.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_paths import design_targets  # noqa: E402

from fps_coords import fvc  # noqa: E402
from fps_coords.instrument import Instrument  # noqa: E402
from fps_coords.sim.fvc import SimulatedFVC, angle_errors  # noqa: E402


def _wok(inst, ids, alpha, beta, fiber):
    x, y, _ = inst.convert(alpha, beta, from_frame="positioner", to_frame="wok", robot=ids, fiber=fiber)
    return np.stack([x, y], -1)


def _rms(v):
    return float(np.sqrt(np.mean(v * v)))


def run_config(inst, seed, turbulence_um, args, remove=True):
    """One configuration: blind move, image, fit + correction, correction move, second image."""
    ids = inst.robots.positioner_id
    fid = inst.fiducials.xy
    rng = np.random.default_rng([args.seed, seed])
    alpha, beta, assigned = design_targets(inst, rng, fill=args.fill)
    e0 = angle_errors(inst, ids, alpha, beta, args.blind_um, rng) * assigned
    ta, tb = alpha + e0[0], beta + e0[1]  # the true angles after the blind move
    expected = _wok(inst, ids, alpha, beta, "metrology")
    expected_boss = _wok(inst, ids, alpha, beta, "boss")
    true1 = _wok(inst, ids, ta, tb, "metrology")
    cam = SimulatedFVC(seed=1000 * seed + 1, turbulence_um=turbulence_um)
    img1 = cam.image(fid, true1, seed=1)

    t0, c0 = time.perf_counter(), time.process_time()
    m1 = fvc.measure(img1.centroids, fid, expected, guess=cam.nominal, positioner_id=ids)
    mx, my = m1.measured_xy[:, 0], m1.measured_xy[:, 1]
    if turbulence_um > 0 and remove:
        held = ~assigned & np.isfinite(mx)
        ref_meas = np.concatenate([m1.fiducial_measured_xy[m1.fiducial_used], m1.measured_xy[held]])
        ref_known = np.concatenate([fid[m1.fiducial_used], expected[held]])
        turb = fvc.remove_turbulence(mx, my, ref_meas, ref_known)
        mx, my = turb.x, turb.y
    corr = fvc.correct(inst, ids, alpha, beta, mx, my, dark=m1.dark, ambiguous=m1.ambiguous, active=assigned)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0

    moved = corr.corrected
    size_um = np.hypot(*(_wok(inst, ids, ta + corr.delta_alpha, tb + corr.delta_beta, "metrology") - true1).T) * 1e3
    eta = angle_errors(inst, ids, corr.alpha, corr.beta, np.hypot(args.exec_um, args.exec_frac * size_um), rng)
    na = np.where(moved, ta + corr.delta_alpha + eta[0], ta)
    nb = np.where(moved, tb + corr.delta_beta + eta[1], tb)
    true2 = _wok(inst, ids, na, nb, "metrology")
    img2 = cam.image(fid, true2, seed=2)
    m2 = fvc.measure(img2.centroids, fid, expected, guess=m1.transform)

    sel = assigned & np.isfinite(m1.offset_um)
    blind = np.hypot(*(true1 - expected)[sel].T) * 1e3
    after = np.hypot(*(true2 - expected)[sel].T) * 1e3
    after_boss = np.hypot(*(_wok(inst, ids, na, nb, "boss") - expected_boss)[sel].T) * 1e3
    seen2 = m2.offset_um[sel]
    return dict(blind_rms=_rms(blind), blind_p90=np.percentile(blind, 90), after_rms=_rms(after),
                after_p90=np.percentile(after, 90), boss_rms=_rms(after_boss), boss_p90=np.percentile(after_boss, 90),
                fid_rms=m1.fiducial_rms_um, dark=int(m1.dark.sum()), amb=int(m1.ambiguous.sum()),
                seen_p90=np.nanpercentile(seen2, 90), ms=dt * 1e3, cpu_ms=dc * 1e3, n=int(sel.sum()),
                clipped=int(corr.flagged(fvc.CorrectionFlag.CLIPPED).sum()),
                dead=int(corr.flagged(fvc.CorrectionFlag.DEAD_BAND).sum()),
                limit=int(corr.flagged(fvc.CorrectionFlag.LIMIT).sum()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--site", nargs="+", default=["APO", "LCO"])
    ap.add_argument("--configs", type=int, default=20)
    ap.add_argument("--turbulence-um", type=float, default=5.0, help="2-D RMS of the turbulence when on (um)")
    ap.add_argument("--blind-um", type=float, default=50.0, help="blind-move error, RMS at the fibre (um)")
    ap.add_argument("--exec-um", type=float, default=2.5, help="correction-move error, RMS at the fibre (um)")
    ap.add_argument("--exec-frac", type=float, default=0.0, help="correction-move error, fraction of its size")
    ap.add_argument("--fill", type=float, default=1.0, help="fraction of robots assigned")
    ap.add_argument("--seed", type=int, default=14)
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    print(f"numpy {np.__version__}, {os.cpu_count()} cpus, {args.configs} configurations per site, fill {args.fill}, "
          f"blind {args.blind_um:g} um, correction move error {args.exec_um:g} um + {args.exec_frac:g} x size")
    rows = []
    for site in args.site:
        inst = Instrument(site)
        run_config(inst, 10_000, 0.0, args)  # warm-up (caches, first-call costs)
        for turb, remove in ((0.0, False), (args.turbulence_um, False), (args.turbulence_um, True)):
            res = []
            for c in range(args.configs):
                r = run_config(inst, c, turb, args, remove)
                res.append(r)
                if args.verbose:
                    print(f"  {site} turb {turb:g} removed {remove} config {c}: " + ", ".join(
                        f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()))
            agg = {k: np.array([r[k] for r in res]) for k in res[0]}
            rows.append((site, turb, remove, agg))
    print()
    print("| site | turbulence um (removed) | blind RMS / p90 um | after 1 correction RMS / p90 um (metrology) | "
          "science fibre RMS / p90 um | fiducial fit RMS um | dark per image | 2nd image measured p90 um | "
          "fit + correction ms wall (cpu) median / max |")
    print("|---|---|---|---|---|---|---|---|---|")
    for site, turb, remove, a in rows:
        # pooled over configurations: the RMS of the per-configuration RMS, the median p90
        pooled = lambda k: float(np.sqrt(np.mean(a[k] ** 2)))  # noqa: E731
        what = f"{turb:g} (removed)" if remove else f"{turb:g}" + (" (not removed)" if turb else "")
        print(f"| {site} | {what} | {pooled('blind_rms'):.1f} / {np.median(a['blind_p90']):.1f} | "
              f"{pooled('after_rms'):.2f} / {np.median(a['after_p90']):.2f} (worst config {a['after_rms'].max():.2f} / "
              f"{a['after_p90'].max():.2f}) | {pooled('boss_rms'):.2f} / {np.median(a['boss_p90']):.2f} | "
              f"{np.median(a['fid_rms']):.2f} | {np.median(a['dark']):.0f} ({a['dark'].min()}-{a['dark'].max()}) | "
              f"{np.median(a['seen_p90']):.2f} | {np.median(a['ms']):.1f} / {a['ms'].max():.1f} "
              f"({np.median(a['cpu_ms']):.1f} / {a['cpu_ms'].max():.1f}) |")


if __name__ == "__main__":
    main()
