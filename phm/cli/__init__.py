"""The ``phm`` command line: it parses arguments, calls a library function or a study, prints
the result and maps errors to exit codes; it holds no logic of its own.

Every command prints a readable summary by default and one JSON object with ``--json``
(stable key names), and exits non-zero on failure (2: bad input, naming the option; 1: a
failed computation). One module per command group: ``simulate`` (``stiffness``, ``simulate``,
``crack``), ``dataset``, ``features``, ``diagnosis`` (``train``, ``evaluate``), ``rul``, ``pipeline`` (``run``).
"""

from __future__ import annotations

import argparse

from phm.cli.common import Parser, finish, run
from phm.cli.dataset import add_dataset_commands
from phm.cli.diagnosis import add_diagnosis_commands
from phm.cli.features import add_features_commands
from phm.cli.rul import add_rul_commands
from phm.cli.pipeline import add_run_command
from phm.cli.simulate import add_simulate_commands
from simulator.version import __version__

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="phm", description="PHM toolkit for the planetary gearbox of a flap EMA.")
    parser.add_argument("--version", action="version", version=f"phm (ema-phm) {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    add_simulate_commands(sub)
    add_diagnosis_commands(sub)
    add_run_command(sub)
    add_dataset_commands(sub)
    add_features_commands(sub)
    add_rul_commands(sub)
    finish(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run(build_parser().parse_args(argv))
