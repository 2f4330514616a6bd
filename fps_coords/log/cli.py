"""``fps-log``: inspect, export and compare MCAP logs of the node suite.

    fps-log inspect night.mcap [--json]
    fps-log export night.mcap /fps/robot/commands -o cmds.csv
    fps-log compare night.mcap [--tolerance 1e-9] [--all-robots] [--live]
    fps-log audit night.mcap [--lockstep | --free-running]

compare recomputes every recorded command from the log's inputs with the nodes' own logic
classes (``--live``: through freshly started field and robot node processes); audit checks the
lineage of the whole log (contract v2). Exit status: 0 on success, 1 when compare finds larger
differences or missing commands or audit finds a violation, 2 for a damaged or unreadable log
(``fps-log inspect --recover`` summarises what is readable of it), 141 when the reader of its
output goes away (``fps-log inspect night.mcap | head``: no traceback).
"""

import argparse
import json
import os
import sys

from .errors import LogError


#: Exit status after the reader of stdout went away (``fps-log inspect ... | head``): 128 + SIGPIPE,
#: what a shell reports for a command killed by a broken pipe.
EXIT_BROKEN_PIPE = 141

_PYTHON_HINT = "LogReader(path, recover=True)"


def _cli_error(exc, opts):
    """A LogError's text for the command line: the reader's Python hint (``LogReader(path,
    recover=True)``) becomes the command that does it, ``fps-log inspect --recover <log>``."""
    text = str(exc)
    if _PYTHON_HINT in text:
        text = text.replace(_PYTHON_HINT, f"'fps-log inspect --recover {opts.log}'")
    return f"fps-log: {text}"


def main(argv=None):
    """``fps-log``; a closed stdout (``| head``) ends it quietly with :data:`EXIT_BROKEN_PIPE`."""
    try:
        code = _main(argv)
        sys.stdout.flush()  # a broken pipe surfaces here, not at interpreter exit
        return code
    except BrokenPipeError:
        # the standard way (Python docs, "Note on SIGPIPE"): no traceback, and stdout pointed at
        # /dev/null so the interpreter's final flush does not raise again
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE


def _main(argv=None):
    p = argparse.ArgumentParser(prog="fps-log", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    a = sub.add_parser("inspect", help="topics, types, counts, rates, time span, metadata")
    a.add_argument("log")
    a.add_argument("--json", action="store_true")
    a.add_argument("--recover", action="store_true", help="summarise what is readable of a damaged log")
    e = sub.add_parser("export", help="one topic to CSV")
    e.add_argument("log")
    e.add_argument("topic")
    e.add_argument("-o", "--output", default="-")
    c = sub.add_parser("compare", help="recompute the robot commands with live field and robot nodes")
    c.add_argument("log")
    c.add_argument("--tolerance", type=float, default=1e-9, help="deg (default 1e-9)")
    c.add_argument("--all-robots", action="store_true", help="print every robot, not only those out of tolerance")
    c.add_argument("--live", action="store_true", help="through live field and robot node processes (slow)")
    u = sub.add_parser("audit", help="check the lineage of every record (design identity, one command per update)")
    u.add_argument("log")
    g = u.add_mutually_exclusive_group()
    g.add_argument("--lockstep", dest="lockstep", action="store_true", default=None,
                   help="judge as a lockstep run (default: from the recording metadata)")
    g.add_argument("--free-running", dest="lockstep", action="store_false")
    opts = p.parse_args(argv)
    try:
        if opts.command == "inspect":
            from .inspect import format_summary, summary
            from .reader import LogReader

            s = summary(LogReader(opts.log, recover=opts.recover))
            print(json.dumps(s, indent=1, default=str) if opts.json else format_summary(s))
            return 0
        if opts.command == "export":
            from .inspect import export_csv

            n = export_csv(opts.log, opts.topic, sys.stdout if opts.output == "-" else opts.output)
            print(f"fps-log: {n} rows", file=sys.stderr)
            return 0
        if opts.command == "audit":
            from .audit import audit

            result = audit(opts.log, opts.lockstep)
            print("\n".join(result.lines()))
            return 0 if result.ok else 1
        if not opts.live:
            from .compare import compare_offline

            result = compare_offline(opts.log, opts.tolerance)
            print("\n".join(result.lines(opts.all_robots)))
            return 0 if result.ok else 1
        from fps_msgs_py import configure_ros_environment

        from .compare import compare

        configure_ros_environment()
        result = compare(opts.log, opts.tolerance)
        print("\n".join(result.lines(opts.all_robots)))
        return 0 if result.ok else 1
    except LogError as exc:
        print(_cli_error(exc, opts), file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
