#!/usr/bin/env python
"""Mutation check of the library tests, run by hand (not by pytest, not in CI):

    .venv/bin/python tests/tools/mutation_check.py [--only NAME ...] [--mutations raise,nan,swap]

For each public transform of fps_coords (the ``a_to_b`` functions of ``fps_coords.__all__``) and
each mutation (``raise`` FPSError; return ``nan`` outputs flagged not ok; ``swap`` the two
outputs), runs the fast, ROS-free library test files in a pytest subprocess (``-x -q``) with that
one function broken (the ``_fps_mutant`` plugin of this folder, ``-p _fps_mutant``, chosen by
the ``FPS_MUTATION`` environment variable), and prints a table transform x mutation ->
red (the suite caught it) / GREEN (it did not). A baseline run without mutation must be green.
Exit status 1 if any mutation survived or the baseline is red.

Not collected by pytest: the name has no ``test_`` prefix and there is no test function here.
"""

import argparse
import os
import re
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TOOLS = os.path.dirname(os.path.abspath(__file__))

#: The library's own test files (no ROS, each a few seconds), fastest-to-fail first.
LIBRARY_TESTS = [
    "tests/test_positioner.py", "tests/test_field_focal.py", "tests/test_planar.py", "tests/test_sky.py",
    "tests/test_boundaries.py", "tests/test_instrument.py", "tests/test_calibration.py",
    "tests/test_collision.py", "tests/test_fuzz_library.py",
]
MUTATIONS = ("raise", "nan", "swap")


def public_transforms():
    sys.path.insert(0, ROOT)
    import fps_coords

    return sorted(n for n in fps_coords.__all__ if re.fullmatch(r"[a-z]+_to_[a-z]+", n))


def run(mutation, files, timeout):
    env = dict(os.environ)
    env["PYTHONPATH"] = TOOLS + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("FPS_MUTATION", None)
    if mutation:
        env["FPS_MUTATION"] = mutation
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-p", "_fps_mutant", *files]
    t0 = time.monotonic()
    try:
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.monotonic() - t0, ""
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("FAILED") or ln.startswith("ERROR")]
    if mutation and "[mutation]" not in proc.stderr:
        return "NOT-APPLIED", time.monotonic() - t0, proc.stderr[-300:]
    verdict = {0: "green", 1: "red", 2: "red"}.get(proc.returncode, f"rc={proc.returncode}")
    return verdict, time.monotonic() - t0, lines[0] if lines else ""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="transforms to break (default: every public one)")
    ap.add_argument("--mutations", default=",".join(MUTATIONS))
    ap.add_argument("--files", nargs="*", help="test files to run (default: the library's, LIBRARY_TESTS)")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per pytest run")
    ap.add_argument("-v", "--verbose", action="store_true", help="print the first failing test of each run")
    args = ap.parse_args(argv)
    names = args.only or public_transforms()
    muts = args.mutations.split(",")
    files = args.files or LIBRARY_TESTS

    base, dt, _ = run(None, files, args.timeout)
    print(f"baseline (no mutation): {base} in {dt:.0f} s", flush=True)
    results, survivors = {}, []
    for name in names:
        for m in muts:
            verdict, dt, first = run(f"{name}:{m}", files, args.timeout)
            results[name, m] = verdict
            if verdict != "red":
                survivors.append((name, m, verdict))
            if args.verbose:
                print(f"  {name}:{m}: {verdict} ({dt:.0f} s) {first}", flush=True)
    width = max(len(n) for n in names)
    print()
    print(f"| {'transform'.ljust(width)} | " + " | ".join(m.ljust(6) for m in muts) + " |")
    print(f"|{'-' * (width + 2)}|" + "|".join("-" * 8 for _ in muts) + "|")
    for name in names:
        print(f"| {name.ljust(width)} | " + " | ".join(
            (results[name, m] if results[name, m] == "red" else results[name, m].upper()).ljust(6) for m in muts) + " |")
    print()
    print(f"{sum(v == 'red' for v in results.values())} of {len(results)} mutations caught (red); "
          f"survivors: {survivors or 'none'}")
    return 0 if base == "green" and not survivors else 1


if __name__ == "__main__":
    sys.exit(main())
