"""The ``workbench`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from controllers import CONTROLLERS
from plants import PLANTS
from plants.validation import ConfigError
from workbench.overrides import parse_assignments
from workbench.scenarios import SCENARIOS
from workbench.simulate import SimulationError

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def _cmd_list(args) -> int:
    print("plants:")
    for name, family in PLANTS.items():
        print(f"  {name:<12} {family.description}")
    print("scenarios:")
    for name, s in SCENARIOS.items():
        print(f"  {name:<19} {s.description}")
    print("controllers:")
    for name, text in CONTROLLERS.items():
        print(f"  {name:<12} {text}")
    return 0


def _cmd_simulate(args) -> int:
    from workbench.runs import simulate_and_write

    if args.controller not in CONTROLLERS:
        raise ConfigError(f"--controller {args.controller!r}: unknown; expected one of {', '.join(CONTROLLERS)}")
    names = [n.strip() for n in args.plant.split(",") if n.strip()]
    runs = simulate_and_write(
        names, args.scenario, parse_assignments(args.set), Path(args.out),
        dt=args.dt, record_interval=args.record_interval, duration=args.duration, plots=not args.no_plots,
    )
    for name, (_, metrics) in runs.items():
        summary = ", ".join(f"{k}={v:.4g}" for k, v in metrics.items())
        print(f"{name}: {summary}")
    print(f"results in {args.out}/")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="workbench", description="Stick-slip control-design workbench")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub.add_parser("list", help="plants, scenarios and controllers").set_defaults(func=_cmd_list)
    sim = sub.add_parser("simulate", help="simulate plants under a scenario")
    sim.add_argument("--plant", required=True, help="plant name, or several separated by commas")
    sim.add_argument("--scenario", required=True)
    sim.add_argument("--controller", default="open-loop")
    sim.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    sim.add_argument("--dt", type=float, default=1e-3, help="simulation step [s] (default 0.001)")
    sim.add_argument("--record-interval", type=float, default=0.01,
                     help="sampling interval of the written signals [s], a multiple of --dt (default 0.01)")
    sim.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario or plant parameter")
    sim.add_argument("--out", required=True, help="output directory")
    sim.add_argument("--no-plots", action="store_true")
    sim.set_defaults(func=_cmd_simulate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"workbench: error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"workbench: simulation failed: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
