"""Optional side-by-side of kaiju (SDSS-V's C++ path planner) and fps_coords.paths on the same
woks and designs: prints numbers, asserts nothing. Never imported by the package or the tests.

    PYTHON bench/bench_kaiju.py [--site APO LCO] [--designs 20] [--start 0] [--fill 1.0] [--seed 2026]
        [--obstacle-buffer MM] [--check-rough]

PYTHON is an interpreter in which ``import kaiju`` works (sdss-kaiju 1.4.1; see
bench/README_kaiju.md for building it in a separate venv); fps_coords is imported from this
checkout. Without kaiju the script says so and exits 2.

Designs: exactly those of bench/bench_paths.py (its ``design_targets``, same seeds
``[seed, d]``, real APO / LCO metrology). For each design:

* **kaiju, as jaeger runs it** (jaeger's kaiju config: 0.1 deg steps, collision buffer 2.0 mm,
  lattice alpha 10 / beta 170, pathGenMDP2 with greed 0.7 / phobia 0.6, getPathPair with
  speed 2 RPM, smoothPoints 21, epsilon 2 x step = 0.2 deg, pathDelay 1 s). A RobotGrid is
  built from *our* loaded metrology (robot hole positions, tangent axes, dx/dy, alpha arm
  length, alpha / beta offsets, fibre positions; flat wok, kHat = z, as in the shipped
  wokCoords), with our fiducials and our GFA collision segments and buffers (fiducial 1.5 mm,
  GFA 2.0 mm; ``--obstacle-buffer`` sets both, e.g. 3 as kaiju's RobotGridCalib). Robots are
  put at the design's targets, the destination is the fold, the path is searched from the
  targets towards the fold (as SDSS-V does) and the executed unfold is jaeger's
  ``from_destination``: each arm's RDP-simplified points, linear in time between them.
* **plan time** = pathGenMDP2, **smoothing time** = getPathPair (Savitzky-Golay + RDP simplify),
  wall s. **deadlocked** = kaiju's deadlockedRobots() (robots that did not reach the fold, or
  encroach on a neighbour, in the reverse search); **% reached** = assigned robots not
  deadlocked. jaeger refuses such a plan (didFail) and re-plans after unassigning; no such
  loop here.
* kaiju's executed unfold, converted to our waypoint format (times of the union of all
  robots' knots, every robot interpolated there: the same piecewise-linear motion), is checked
  with :func:`fps_coords.paths.verify_path` under OUR collision model (default buffers): designs
  whose executed path collides, robots involved (robot-robot / robot-obstacle pairs), the closest
  clearance (mm, negative = overlap). A pose with beta outside [0, 180] counts as a collision in
  our model (an invalid pose): the smoothing can overshoot there. ``--check-rough`` also checks kaiju's unsmoothed 0.1 deg
  path (every step), to tell what the smoothing adds.
* **ours**: :func:`fps_coords.paths.plan_paths` on the same targets, as bench_paths.py does.

Geometry (checked at start-up, printed): kaiju's beta collision segment is, like ours, from the
beta axis to L = 16.2 - (sqrt(b^2 + 0.3^2) - 0.55) mm along beta-arm +x, grown by the buffer b,
and two elements collide when their segments are closer than the sum of buffers. The script
compares kaiju's collisionSegWokXYZ with our model's beta segments for the design poses and
prints the largest difference. Known differences: kaiju computes 3-D segment distances at the
robots' element height (the shipped woks are flat, so the same); kaiju has no GFA "housing"
notion, it is fed our housing segment; kaiju's ``fiducialWatch`` restriction (beta <
41.29 - 1.31 alpha forbidden for robots next to a fiducial, set by its calibration loader)
is NOT set here, so kaiju solves our problem, not a stricter one. kaiju adds
``maxDisplacement`` = 2 sin(step) (7.4 + 15) = 0.078 mm (0.1 deg steps) to every robot-robot
collision distance, but nothing to robot-fiducial and robot-GFA distances: a design with a
robot pair closer than 0.078 mm beyond the buffers is "Kaiju-collided" at its targets and
pathGenMDP2 refuses it (counted as refused; jaeger would first decollide), and obstacle
clearances are the ones kaiju's smoothing erodes without any margin. kaiju's smoothing
(Savitzky-Golay, 21 points) can also overshoot beta past 180 deg near targets at large beta.
"""

import argparse
import contextlib
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

try:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import kaiju  # noqa: F401
        from kaiju.robotGrid import RobotGrid
except Exception as exc:  # ImportError, or a broken build
    print(f"bench_kaiju: kaiju is not importable here ({type(exc).__name__}: {exc}).\n"
          f"It is an optional extra: build sdss-kaiju 1.4.1 in a separate venv "
          f"(bench/README_kaiju.md) and run this script with that venv's python.", file=sys.stderr)
    sys.exit(2)

from bench_paths import design_targets  # noqa: E402

from fps_coords.collision import COLLISION_DEFAULTS, CollisionModel  # noqa: E402
from fps_coords.instrument import Instrument  # noqa: E402
from fps_coords.paths import FOLD_ALPHA, FOLD_BETA, PathStatus, plan_paths, verify_path  # noqa: E402
from fps_coords.positioner import BETA_MAX, BETA_MIN  # noqa: E402

#: jaeger's kaiju settings (jaeger/etc/jaeger_APO.yml, jaeger_LCO.yml: same values).
KAIJU = dict(ang_step=0.1, collision_buffer=2.0, speed=2, smooth_points=21, collision_shrink=0.08,
             path_delay=1, epsilon_factor=2, greed=0.7, phobia=0.6)
#: coordio.defaults.POSITIONER_HEIGHT (mm): height of the collision plane above the holes.
HEIGHT = 143.1


@contextlib.contextmanager
def _quiet_stdout():
    """kaiju's C++ prints progress on fd 1: send it to /dev/null for the duration."""
    sys.stdout.flush()
    fd = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(fd, 1)
        os.close(fd)
        os.close(null)


def make_grid(inst, model, seed, obstacle_buffer=None):
    """A kaiju RobotGrid of this wok from our metrology, fiducials and GFA segments."""
    step = KAIJU["ang_step"]
    grid = RobotGrid(stepSize=step, epsilon=step * KAIJU["epsilon_factor"], seed=seed)
    r = inst.robots
    for k in range(len(r)):
        grid.addRobot(
            robotID=int(r.positioner_id[k]), holeID=str(r.hole_id[k]),
            basePos=[float(r.origin[k, 0]), float(r.origin[k, 1]), 0.0], hasApogee=bool(r.has_apogee[k]),
            iHat=[float(r.x_hat[k, 0]), float(r.x_hat[k, 1]), 0.0],
            jHat=[float(r.y_hat[k, 0]), float(r.y_hat[k, 1]), 0.0], kHat=[0.0, 0.0, 1.0],
            dxyz=[float(r.offset[k, 0]), float(r.offset[k, 1]), 0.0],
            alphaLen=float(r.alpha_length[k]), alphaOffDeg=float(r.alpha_offset[k]),
            betaOffDeg=float(r.beta_offset[k]), elementHeight=HEIGHT,
            metBetaXY=[float(v) for v in r.fibers["metrology"][k]],
            bossBetaXY=[float(v) for v in r.fibers["boss"][k]],
            apBetaXY=[float(v) for v in r.fibers["apogee"][k]],
            collisionBuffer=KAIJU["collision_buffer"])
    fb = model.fiducial_buffers if obstacle_buffer is None else np.full(len(model.fiducial_xy), obstacle_buffer)
    for k, (x, y) in enumerate(model.fiducial_xy):
        grid.addFiducial(k, [float(x), float(y), HEIGHT], collisionBuffer=float(fb[k]))
    gb = model.gfa_buffers if obstacle_buffer is None else np.full(len(model.gfa_segments), obstacle_buffer)
    for k, seg in enumerate(model.gfa_segments):
        grid.addGFA(k, [[float(seg[0, 0]), float(seg[0, 1]), HEIGHT], [float(seg[1, 0]), float(seg[1, 1]), HEIGHT]],
                    collisionBuffer=float(gb[k]))
    grid.initGrid()
    grid.setCollisionBuffer(KAIJU["collision_buffer"])
    return grid


def segment_difference(grid, model, ids, a, b):
    """Largest distance (mm) between kaiju's and our beta collision segment ends at poses (a, b)."""
    for k, pid in enumerate(ids):
        grid.robotDict[int(pid)].setAlphaBeta(float(a[k]), float(b[k]))
    s0, s1, _ = model.beta_segments(a, b)
    kj = np.array([grid.robotDict[int(pid)].collisionSegWokXYZ for pid in ids])  # (N, 2, 3)
    return max(np.hypot(*(kj[:, 0, :2] - s0).T).max(), np.hypot(*(kj[:, 1, :2] - s1).T).max())


def executed_unfold(grid, ids, dt, rough=False):
    """kaiju's executed fold -> target motion as (time, alpha, beta) waypoints (T,), (T, N).

    The smoothed path is jaeger's from_destination: per arm the RDP-simplified points of
    getPathPair (step index, deg), linear in time between them, time-reversed. All robots'
    knots are merged, so the returned linear interpolation is the same motion exactly.
    ``rough``: the unsmoothed 0.1 deg search path instead (every step).
    """
    rob = [grid.robotDict[int(p)] for p in ids]
    if rough:
        ap = np.array([[x[1] for x in r.alphaPath] for r in rob]).T
        bp = np.array([[x[1] for x in r.betaPath] for r in rob]).T
        steps = np.arange(len(ap), dtype=float)
    else:
        sa = [np.asarray(r.simplifiedAlphaPath, float) for r in rob]
        sb = [np.asarray(r.simplifiedBetaPath, float) for r in rob]
        steps = np.unique(np.concatenate([s[:, 0] for s in sa + sb]))
        ap = np.stack([np.interp(steps, s[:, 0], s[:, 1]) for s in sa], 1)
        bp = np.stack([np.interp(steps, s[:, 0], s[:, 1]) for s in sb], 1)
    t = steps * dt
    return t[-1] - t[::-1], ap[::-1].copy(), bp[::-1].copy()


def run_kaiju(inst, model, ta, tb, asg, seed, args):
    ids = inst.robots.positioner_id
    t0 = time.perf_counter()
    grid = make_grid(inst, model, seed, args.obstacle_buffer)
    build = time.perf_counter() - t0
    seg_err = segment_difference(grid, model, ids, ta, tb)
    for k, pid in enumerate(ids):
        r = grid.robotDict[int(pid)]
        r.setAlphaBeta(float(ta[k]), float(tb[k]))
        r.setDestinationAlphaBeta(FOLD_ALPHA, FOLD_BETA)
    n_init = grid.getNCollisions()
    out = dict(build=build, seg_err=seg_err, init_collisions=n_init)
    t0 = time.perf_counter()
    try:
        with _quiet_stdout():
            grid.pathGenMDP2(KAIJU["greed"], KAIJU["phobia"])
    except RuntimeError as exc:
        out.update(error=str(exc))
        return out
    out["plan"] = time.perf_counter() - t0
    dead = set(int(x) for x in grid.deadlockedRobots())
    out["did_fail"] = bool(grid.didFail)
    out["mdp2iter"] = int(grid.mdp2iter)
    t0 = time.perf_counter()
    with _quiet_stdout():
        grid.getPathPair(speed=KAIJU["speed"], smoothPoints=KAIJU["smooth_points"],
                         collisionShrink=KAIJU["collision_shrink"], pathDelay=KAIJU["path_delay"])
    out["smooth"] = time.perf_counter() - t0
    is_dead = np.array([int(p) in dead for p in ids])
    out["deadlocked"] = int(is_dead.sum())
    out["deadlocked_assigned"] = int((is_dead & asg).sum())
    out["frac"] = 100.0 * float((asg & ~is_dead).sum()) / max(int(asg.sum()), 1)
    dt = KAIJU["ang_step"] / (KAIJU["speed"] * 6.0)
    t, a, b = executed_unfold(grid, ids, dt)
    out["duration"] = float(t[-1])
    out["knots"] = len(t)
    t0 = time.perf_counter()
    chk = verify_path(model, t, a, b)
    out["verify"] = time.perf_counter() - t0
    n = model.n_robots
    pairs = chk.colliding_pairs
    out.update(clean=chk.clean, min_clearance=chk.min_clearance, collided=int(chk.collided.sum()),
               collided_robot_pairs=len({tuple(p) for p in pairs[pairs[:, 1] < n].tolist()}),
               collided_obstacle_pairs=len({tuple(p) for p in pairs[pairs[:, 1] >= n].tolist()}),
               collided_dead=int((chk.collided & is_dead).sum()),
               beta_out=int(((b < BETA_MIN) | (b > BETA_MAX)).any(0).sum()),
               beta_range=(float(b.min()), float(b.max())),
               hits=sorted({f"{_name(model, i)} ~ {_name(model, j)}" for i, j in pairs.tolist()}))
    # the executed end poses against the design (robots not deadlocked must end on target)
    ok = ~is_dead
    out["end_err"] = float(max(np.abs(a[-1, ok] - ta[ok]).max(initial=0), np.abs(b[-1, ok] - tb[ok]).max(initial=0)))
    if args.check_rough:
        tr, ar, br = executed_unfold(grid, ids, dt, rough=True)
        rc = verify_path(model, tr, ar, br)
        out.update(rough_clean=rc.clean, rough_min_clearance=rc.min_clearance, rough_collided=int(rc.collided.sum()))
    return out


def _name(model, e):
    """'robot <positioner id>', 'fiducial <id>' or 'GFA <id>' of an element row of the model."""
    n, nf = model.n_robots, len(model.fiducial_xy)
    if e < n:
        return f"robot {int(model.robots.positioner_id[e])}"
    if e < n + nf:
        return f"fiducial {model.metrology.fiducials.fiducial_id[e - n]}"
    return f"GFA {int(model.metrology.gfas.gfa_id[e - n - nf])}"


def run_ours(model, ta, tb, asg):
    t0 = time.perf_counter()
    plan = plan_paths(model, ta, tb)
    el = time.perf_counter() - t0
    st = plan.status
    return dict(plan=el, duration=plan.duration, deadlocked=int((st == PathStatus.DEADLOCKED).sum()),
                left=int((st == PathStatus.LEFT_FOLDED).sum()),
                frac=100.0 * int((plan.reached & asg).sum()) / max(int(asg.sum()), 1),
                min_clearance=plan.min_clearance, clean=plan.clean)


def _mm(v, fmt="{:.2f}"):
    v = [x for x in v if x is not None]
    return (fmt.format(np.median(v)) + " / " + fmt.format(np.max(v))) if v else "-"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--site", nargs="+", default=["APO", "LCO"])
    ap.add_argument("--designs", type=int, default=20)
    ap.add_argument("--fill", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--start", type=int, default=0, help="first design index (designs start .. start + designs - 1)")
    ap.add_argument("--obstacle-buffer", type=float, default=None,
                    help="kaiju's fiducial and GFA buffer (mm); default: our model's (1.5 / 2.0)")
    ap.add_argument("--check-rough", action="store_true", help="also verify kaiju's unsmoothed path")
    args = ap.parse_args(argv)
    print(f"kaiju {kaiju.__version__}, numpy {np.__version__}, {os.cpu_count()} cpus, {args.designs} designs per site, "
          f"fill {args.fill}, kaiju settings {KAIJU}, obstacle buffer "
          f"{args.obstacle_buffer if args.obstacle_buffer is not None else 'ours'}", flush=True)
    rows = []
    for site in args.site:
        inst = Instrument(site)
        model = CollisionModel(inst, **COLLISION_DEFAULTS)
        plan_paths(model, np.full(model.n_robots, FOLD_ALPHA), np.full(model.n_robots, FOLD_BETA))  # warm-up
        ks, os_ = [], []
        for d in range(args.start, args.start + args.designs):
            rng = np.random.default_rng([args.seed, d])
            ta, tb, asg = design_targets(inst, rng, fill=args.fill)
            k = run_kaiju(inst, model, ta, tb, asg, seed=d, args=args)
            o = run_ours(model, ta, tb, asg)
            ks.append(k)
            os_.append(o)
            if "error" in k:
                print(f"  {site} design {d}: kaiju refused: {k['error']} ({k['init_collisions']} robots kaiju-collided "
                      f"at the targets)", flush=True)
            else:
                extra = (f", rough clean {k['rough_clean']} (min {k['rough_min_clearance']:.3f} mm, "
                         f"{k['rough_collided']} robots)") if args.check_rough else ""
                print(f"  {site} design {d}: {int(asg.sum())} assigned | kaiju plan {k['plan']:.2f} s "
                      f"(mdp2 iter {k['mdp2iter']}, didFail {k['did_fail']}), smooth {k['smooth']:.2f} s, "
                      f"move {k['duration']:.1f} s, deadlocked {k['deadlocked']} ({k['deadlocked_assigned']} assigned), "
                      f"reached {k['frac']:.2f} %, executed path under our model: clean {k['clean']}, "
                      f"{k['collided']} robots collided ({k['collided_robot_pairs']} robot pairs, "
                      f"{k['collided_obstacle_pairs']} obstacle pairs, {k['beta_out']} with beta outside [0, 180]: "
                      f"{k['beta_range'][0]:.3f} .. {k['beta_range'][1]:.3f} deg, "
                      f"{k['collided_dead']} of them deadlocked), "
                      f"min clearance {k['min_clearance']:.3f} mm{' (' + ', '.join(k['hits']) + ')' if k['hits'] else ''}, verify {k['verify']:.2f} s on {k['knots']} "
                      f"waypoints, end err {k['end_err']:.2g} deg, segment diff {k['seg_err']:.1e} mm{extra} | "
                      f"ours {o['plan']:.2f} s, move {o['duration']:.1f} s, deadlocked {o['deadlocked']}, "
                      f"left folded {o['left']}, reached {o['frac']:.2f} %, min clearance {o['min_clearance']:.3f} mm, "
                      f"clean {o['clean']}", flush=True)
        good = [k for k in ks if "error" not in k]
        rows.append((site, "kaiju 1.4.1 MDP2", len(good), _mm([k["plan"] for k in good]),
                     _mm([k["smooth"] for k in good]), _mm([k["duration"] for k in good], "{:.1f}"),
                     _mm([k["deadlocked"] for k in good], "{:.0f}"),
                     (f"{np.median([k['frac'] for k in good]):.2f} / {np.min([k['frac'] for k in good]):.2f}"
                      if good else "-"),
                     f"{sum(not k['clean'] for k in good)} / {len(good)}",
                     (f"{sum(k['collided'] for k in good)} / {max(k['collided'] for k in good)}" if good else "-"),
                     f"{min(k['min_clearance'] for k in good):.3f}" if good else "-",
                     f"{len(ks) - len(good)} refused"))
        rows.append((site, "fps_coords plan_paths", len(os_), _mm([o["plan"] for o in os_]), "(included)",
                     _mm([o["duration"] for o in os_], "{:.1f}"),
                     _mm([o["deadlocked"] + o["left"] for o in os_], "{:.0f}"),
                     f"{np.median([o['frac'] for o in os_]):.2f} / {np.min([o['frac'] for o in os_]):.2f}",
                     f"{sum(not o['clean'] for o in os_)} / {len(os_)}", "0 / 0" if all(o["clean"] for o in os_)
                     else "see log", f"{min(o['min_clearance'] for o in os_):.3f}", ""))
        seg = max((k["seg_err"] for k in ks), default=float("nan"))
        print(f"  {site}: largest difference between kaiju's and our beta collision segments at the design poses: "
              f"{seg:.2e} mm", flush=True)
    print()
    print("| site | planner | designs | plan s (median / max) | smoothing s (median / max) | move s (median / max) | "
          "deadlocked or left folded (median / max) | % assigned reached (median / min) | designs whose executed "
          "path collides (our model) | robots in collisions (total / max per design) | closest clearance mm | note |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(str(x) for x in r) + " |")


if __name__ == "__main__":
    main()
