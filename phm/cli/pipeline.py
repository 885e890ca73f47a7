"""``phm run PIPELINE.toml``: a pipeline file end to end (``phm.pipeline``)."""

from __future__ import annotations

import sys

from phm.cli.common import JSON_HELP, emit
from phm.pipeline import load_pipeline, run_pipeline
from phm.report.headline import headline_rows

__all__ = ["add_run_command"]


def _cmd_run(args) -> int:
    pipe = load_pipeline(args.pipeline)
    echo = (lambda m: print(m, file=sys.stderr)) if args.json else print
    summary = run_pipeline(pipe, force=args.force, echo=echo)
    lines = [f"Pipeline '{pipe.name}' finished; outputs in {pipe.output}"]
    lines += [f"  report: {r}" for r in summary["reports"]]
    for name, numbers in summary["headline"].items():
        lines.append(f"Headline numbers of step '{name}':")
        lines += [f"  {row['what it measures']}: {row['value']}" for row in headline_rows(numbers)]
    emit(summary, args.json, lines)
    return 0


def add_run_command(sub) -> None:
    """Add ``run`` to a subparsers object."""
    r = sub.add_parser("run", help="run a pipeline file (cached steps are skipped)",
                       description="Run a pipeline file's steps in dependency order. A step is skipped when its "
                                   "settings, files and inputs are unchanged and its outputs are still there with "
                                   "the checksums recorded in OUTPUT/STEP/step.json; otherwise it reruns, and so "
                                   "do the steps that read its outputs.")
    r.add_argument("pipeline", metavar="PIPELINE.toml", help="the pipeline file, e.g. pipelines/quickstart.toml")
    r.add_argument("--force", action="store_true",
                   help="rerun every step from an empty step folder (a generate step regenerates its whole "
                        "dataset instead of keeping the complete recordings; default: skip the steps that are up to "
                        "date)")
    r.add_argument("--json", action="store_true", help=JSON_HELP + " (the step lines go to stderr)")
    r.set_defaults(func=_cmd_run)


