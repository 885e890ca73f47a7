"""What every ``phm`` command module shares: the argument parser (usage errors exit 2), the
argument types, the printing of a summary, and the run wrapper that maps errors to exit codes.

Library functions raise :class:`phm.errors.ParameterError` in their own words
(``run_rul.filter: value 'x' must be one of [...]``); :func:`run` names the option instead
(``--filter: value 'x' must be one of [...]``): each command's options are looked up by the
parameter's name (the option's ``dest``), plus the aliases a command sets with
``set_defaults(option_names={"n_particles": "--particles"})``.
"""

from __future__ import annotations

import argparse
import json
import sys

from phm.errors import ParameterError

__all__ = ["Parser", "run", "finish", "emit", "number", "positive_float", "non_negative_float", "positive_int", "fraction"]


class Parser(argparse.ArgumentParser):
    def error(self, message):
        self.print_usage(sys.stderr)
        self.exit(2, f"phm: error: {message}\n")


def emit(summary: dict, as_json: bool, lines: list[str]) -> None:
    """One JSON object (``--json``) or the readable lines."""
    if as_json:
        print(json.dumps(summary, indent=2, allow_nan=True))
    else:
        print("\n".join(lines))


def number(cast, ok, rule):
    """An argparse type: ``cast(text)`` that must satisfy ``ok`` (``rule`` says how)."""
    what = "an integer" if cast is int else "a number"

    def parse(text: str):
        try:
            value = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"value {text!r} is not {what}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"value {text!r} must be {rule}")
        return value

    return parse


positive_float = number(float, lambda v: v > 0, "> 0")
non_negative_float = number(float, lambda v: v >= 0, ">= 0")
positive_int = number(int, lambda v: v >= 1, ">= 1")
fraction = number(float, lambda v: 0.0 <= v < 1.0, "in [0, 1)")


def option_names(parser: argparse.ArgumentParser) -> dict[str, str]:
    """dest -> the option as a user types it (the long form; a positional's metavar)."""
    names = {}
    for action in parser._actions:  # argparse keeps its actions here; there is no public accessor
        if action.dest in (argparse.SUPPRESS, "help"):
            continue
        longs = [s for s in action.option_strings if s.startswith("--")]
        names[action.dest] = longs[0] if longs else (action.option_strings[0] if action.option_strings
                                                     else str(action.metavar or action.dest.upper()))
    return names


def _option_for(args, exc: ParameterError) -> str | None:
    names = dict(getattr(args, "option_table", {}))
    names.update(getattr(args, "option_names", {}))
    return names.get(exc.parameter)


def run(args) -> int:
    """Call the parsed command's handler and turn errors into exit codes: bad input
    (ValueError) 2, a failed computation (FloatingPointError, RuntimeError) 1."""
    name = " ".join(str(getattr(args, k)) for k in ("command", "what", "dataset_command") if getattr(args, k, None))
    try:
        return args.func(args)
    except ParameterError as exc:
        option = _option_for(args, exc)
        print(f"phm {name}: error: {exc.renamed(option) if option else exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"phm {name}: error: {exc}", file=sys.stderr)
        return 2
    except (FloatingPointError, RuntimeError) as exc:
        print(f"phm {name}: failed: {exc}", file=sys.stderr)
        return 1


def finish(parser: argparse.ArgumentParser) -> None:
    """Record every leaf command's option table (after all its arguments are added)."""
    for action in parser._actions:  # argparse keeps its actions here; there is no public accessor
        if isinstance(action, argparse._SubParsersAction):  # the subcommands' parsers
            for sub in action.choices.values():
                if sub.get_default("func") is not None:
                    sub.set_defaults(option_table=option_names(sub))
                finish(sub)
