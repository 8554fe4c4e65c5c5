"""The ``moe-demo`` command line.

Exit status: 0 on success (``replay``: 1 when a replayed decision differs), 2 on bad input (a
malformed scenario, a missing file or model), with one line on stderr naming the file, the key
and what was expected (or the command to run).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

from demo.cli import analyse, batch, bench, bounds, evaluate, files, report, run, train
from demo.config.loader import ConfigError
from demo.errors import UserError
from detectors.io import FormatVersionError

EXIT_BAD_INPUT = 2
COMMAND_MODULES = (files, run, batch, train, evaluate, analyse, bounds, bench, report)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="moe-demo",
        description="Closed-loop multimodal anomaly detection on a simulated Franka Panda.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    # A SIGTERM (kill, a job scheduler) ends a run as Ctrl-C does: the worker pool is
    # terminated with it instead of running on as orphans, and finished episodes stay written.
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, UserError, FormatVersionError) as err:
        print(f"moe-demo: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("moe-demo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
