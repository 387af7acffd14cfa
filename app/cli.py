"""The ``rownav`` command line (CONTRACT.md Sec. 1).

Each subcommand's work lives in its own module, imported only when that subcommand runs, so
``rownav metrics`` does not pay for FastAPI and ``rownav serve`` does not pay for matplotlib.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand -> (module, function); each function takes the parsed args and returns an exit code
_HANDLERS = {
    "serve": ("app.cmd_serve", "run"),
    "sim-eval": ("app.cmd_simeval", "run"),
    "replay": ("app.cmd_replay", "run"),
    "metrics": ("app.cmd_metrics", "run"),
    "bench": ("app.cmd_bench", "run"),
    "db": ("app.cmd_db", "run"),
    "sim-devices": ("app.cmd_simdevices", "run"),
}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rownav", description="RTK-GNSS row navigation appliance")
    p.add_argument("--version", action="store_true", help="print the version and exit")
    sub = p.add_subparsers(dest="command", metavar="{serve,sim-eval,replay,metrics,bench,db,sim-devices}")

    s = sub.add_parser("serve", help="the appliance: HTTP API, web page, control loop")
    s.add_argument("--config", help="configuration file (YAML or JSON)")
    s.add_argument("--sim", action="store_true", help="run on the simulator instead of serial ports")
    s.add_argument("--sim-rate", type=float, default=1.0, help="simulated time per wall second")
    s.add_argument("--host")
    s.add_argument("--port", type=int)
    s.add_argument("--viewer-port", type=int, help="Viser 3-D view port (0 turns it off)")
    s.add_argument("--db", help="SQLite database path")

    e = sub.add_parser("sim-eval", help="batch simulation of the paper's evaluation")
    e.add_argument("--route", required=True, help="waypoint CSV")
    e.add_argument("--controllers", default="pp,pid,nmpc,hybrid")
    e.add_argument("--localization", default="single,dual")
    e.add_argument("--runs", type=int, default=10)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--jobs", type=int, default=1)
    e.add_argument("--json", action="store_true")
    e.add_argument("--plots", help="directory for the results figure (PNG)")
    e.add_argument("--config", help="configuration file")
    e.add_argument("--paper", help="the paper's Table 3 as CSV (default: paper-table3.csv next to the route)")

    r = sub.add_parser("replay", help="decode a recorded receiver or IMU byte stream")
    r.add_argument("--format", required=True, choices=["nmea", "um982", "hwt905"])
    r.add_argument("file")
    r.add_argument("--json", action="store_true")
    r.add_argument("--config", help="configuration file (gates)")

    m = sub.add_parser("metrics", help="the paper's run-level metrics from a run log")
    m.add_argument("log")
    m.add_argument("--json", action="store_true")
    m.add_argument("--config", help="configuration file (evaluation section)")

    b = sub.add_parser("bench", help="benchmarks that print figures")
    bsub = b.add_subparsers(dest="bench", metavar="{nmpc,loop}")
    bn = bsub.add_parser("nmpc", help="solve NMPC problems from a cases file")
    bn.add_argument("--cases", help="JSON cases file (default: the committed tests/data/nmpc_cases.json)")
    bn.add_argument("--json", action="store_true")
    bn.add_argument("--compare-fd", action="store_true", help="also time finite-difference SLSQP")
    bn.add_argument("--config", help="configuration file")
    bl = bsub.add_parser("loop", help="control-loop period under HTTP load")
    bl.add_argument("--seconds", type=float, default=20.0)
    bl.add_argument("--clients", type=int, default=50)
    bl.add_argument("--json", action="store_true")

    d = sub.add_parser("db", help="database maintenance")
    dsub = d.add_subparsers(dest="db_command", metavar="{upgrade}")
    du = dsub.add_parser("upgrade", help="apply migrations")
    du.add_argument("--db", help="SQLite database path")
    du.add_argument("--config", help="configuration file")

    v = sub.add_parser("sim-devices", help="the simulated robot behind serial-port links, for a hardware configuration")
    v.add_argument("--dir", required=True, help="existing directory for the links gnss/imu/um982/feather and status.json")
    v.add_argument("--source", choices=["single", "dual"], help="localization set-up (default: the config's)")
    v.add_argument("--config", help="configuration file (the server's: gates, mounting, source)")
    v.add_argument("--seed", type=int, help="simulator seed (default: sim.seed)")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        from app.version import VERSION

        print(VERSION)
        return 0
    if not args.command:
        parser.print_help()
        return 2
    if args.command == "bench" and not args.bench:
        parser.parse_args(["bench", "--help"])
    if args.command == "db" and not args.db_command:
        parser.parse_args(["db", "--help"])
    module_name, func = _HANDLERS[args.command]
    handler = getattr(importlib.import_module(module_name), func)
    try:
        return int(handler(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
