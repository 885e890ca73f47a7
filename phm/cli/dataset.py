"""``phm dataset ...``: generate, import, info, verify, index, export.

Mounted into the main parser with ``add_dataset_commands(sub)``.

Exit codes: 0 ok, 1 failures (failed runs, runs lost with a dying worker, bad files), 2 bad
input (a ValueError: unreadable recipe, not a dataset folder, conflicting options, an output
folder holding another recipe's dataset without --overwrite); generate stopped by SIGINT 130,
by SIGTERM 143 (what is complete is kept; a rerun resumes).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from phm.cli.common import JSON_HELP, Output, add_overwrite, emit, positive_int
from phm.data.generate import ForeignDataset, GenerationError, generate
from phm.data.importer import import_recordings, load_import_spec
from phm.data.manifest import Dataset, dataset_summary, export_csv, rebuild_manifest, verify_dataset

__all__ = ["add_dataset_commands"]


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000.0
    return f"{n} B"  # pragma: no cover


# --------------------------------------------------------------------------------------


def _cmd_generate(args) -> int:
    try:
        summary = generate(args.recipe, args.output, workers=args.workers, scheduler=args.scheduler,
                           overwrite=args.overwrite, progress=not args.no_progress)
    except GenerationError as exc:
        print(f"phm dataset generate: failed: {exc}", file=sys.stderr)
        return 1
    except ForeignDataset as exc:
        raise ForeignDataset(exc.value, exc.found, exc.expected, replace="--overwrite") from None
    lines = []
    if summary["replaced"]:
        lines.append(f"Replaced {summary['replaced']['dataset']} ({summary['replaced']['recordings_removed']} "
                     "recordings removed)")
    lines += [f"Dataset '{summary['recipe']}' in {summary['output']}: {summary['recordings']} recordings "
              f"({summary['generated']} generated, {summary['skipped']} already complete, {summary['failed']} failed"
              + (f", {len(summary['not_generated'])} not generated" if summary["not_generated"] else "")
              + f") in {summary['seconds']:.1f} s on {summary['executor']}",
              f"  {summary['recorded_seconds']:g} recorded seconds; manifest {summary['manifest']}"]
    for f in summary["failures"]:
        lines.append(f"  FAILED run {f['index']} ({f['path']}): {f['error']}")
        lines.append(f"    parameters: {json.dumps(f['params'])}")
    for f in summary["not_generated"]:
        lines.append(f"  not generated: run {f['index']} ({f['path']}): {f['reason']}")
    if summary["failures"] or summary["not_generated"]:
        lines.append("  rerun the same command to retry the missing runs (complete files are kept)")
    emit(summary, args.json, lines)
    return 1 if summary["failed"] or summary["not_generated"] else 0


def _incomplete(s: dict) -> str:
    """`` (INCOMPLETE: why)`` when dataset.json says the dataset is not complete."""
    if s["complete"] in (None, True):
        return ""
    why = [f"{len(s['left_out'])} bad file(s) left out by `phm dataset index`"] if s["left_out"] else []
    if s["planned"] is not None and s["recordings"] < s["planned"]:
        why.append(f"{s['recordings']} of {s['planned']} planned recordings")
    return f" (INCOMPLETE: {'; '.join(why) or 'some runs failed'})"


def _cmd_info(args) -> int:
    ds = Dataset(args.directory)
    s = dataset_summary(ds)
    lines = [f"Dataset {s['name'] or ''} in {s['directory']}: {s['recordings']} recordings, "
             f"{s['recorded_seconds']:g} recorded seconds, {_size(s['size_bytes'])}" + _incomplete(s),
             f"  sample rates: {', '.join(f'{r:g} Hz' for r in s['sample_rates_hz'])}"]
    lines += [f"  left out {b['path']}: {b['reason']}" for b in s["left_out"]]
    if s["channels"] and "error" not in s["channels"][0]:
        for role in ("sensor", "truth"):
            named = [f"{c['name']} [{c['unit']}]" for c in s["channels"] if c["role"] == role]
            lines.append(f"  {role} channels ({len(named)}): {', '.join(named)}")

    def describe(d: dict) -> str:
        if d["type"] == "number":
            rng = f"{d['min']:.6g} .. {d['max']:.6g}" if d["min"] is not None else "non-finite"
            vals = d.get("values")
            return f"{rng} ({d['distinct']} distinct" + (f": {', '.join(f'{k} x{v}' for k, v in vals.items())})"
                                                          if vals and d['distinct'] <= 6 else ")")
        vals = d.get("values")
        return ", ".join(f"{k} x{v}" for k, v in vals.items()) if vals else f"{d['distinct']} distinct values"

    for title, group in (("labels", s["labels"]), ("conditions", s["conditions"])):
        lines.append(f"  {title}:")
        for k, d in group.items():
            lines.append(f"    {k}: {describe(d)}")
    emit(s, args.json, lines)
    return 0


def _cmd_verify(args) -> int:
    s = verify_dataset(args.directory, progress=None if not args.json else False)
    lines = [f"{s['directory']}: {s['checked']} recordings checked, "
             + ("all OK" if s["ok"] else f"{len(s['bad'])} BAD")]
    for b in s["bad"]:
        lines.append(f"  BAD {b['path']}: {b['reason']}")
    for w in s["warnings"]:
        lines.append(f"  warning {w['path']}: {w['reason']}")
    emit(s, args.json, lines)
    return 0 if s["ok"] else 1


def _cmd_index(args) -> int:
    entries, bad = rebuild_manifest(args.directory, write=True, progress=None if not args.json else False)
    s = {"directory": str(args.directory), "recordings": len(entries), "bad": bad, "ok": not bad,
         "manifest": str(Path(args.directory) / "manifest.jsonl")}
    lines = [f"{args.directory}: manifest rebuilt from {len(entries)} recording files"
             + (f", {len(bad)} bad files left out" if bad else "")]
    lines += [f"  BAD {b['path']}: {b['reason']}" for b in bad]
    emit(s, args.json, lines)
    return 0 if not bad else 1


def _cmd_export(args) -> int:
    s = export_csv(args.directory, args.output, progress=not args.json)
    lines = [f"{s['recordings']} recordings exported as CSV to {s['output']} ({_size(s['size_bytes'])}); "
             f"index {s['index']}"]
    lines += [f"  BAD {b['path']}: {b['reason']}" for b in s["bad"]]
    emit(s, args.json, lines)
    return 0 if not s["bad"] else 1


# --------------------------------------------------------------------------------------


def _import_lines(s: dict) -> list[str]:
    gt = s["gear_train"]
    lines = [f"Imported {s['n_recordings']} recordings into {s['output']} ({s['recorded_seconds']:g} recorded "
             f"seconds, {s['seconds']:.1f} s); manifest {s['manifest']}",
             f"  gear train: {gt['sun_teeth']}/{gt['planet_teeth']}/{gt['ring_teeth']} teeth, {gt['n_planets']} "
             f"planets, {gt['pole_pairs']} pole pairs",
             "  channels:"]
    lines += [f"    {c['name']} [{c['unit']}] <- column {c['column']!r} [{c['source_unit']}] x {c['factor']:.6g}"
              for c in s["channels"]]
    lines.append(f"  time: {s['n_resampled']} of {s['n_recordings']} recordings resampled onto a uniform grid "
                 f"(largest time-step jitter {100 * s['max_time_jitter_fraction']:.3g} % of a sample period)")
    return lines


def _cmd_import(args) -> int:
    summary = import_recordings(args.source, args.output, load_import_spec(args.spec)).to_dict()
    print(json.dumps(summary, indent=2, allow_nan=True) if args.json else "\n".join(_import_lines(summary)))
    return 0


def _add_import_command(sub) -> None:
    p = sub.add_parser(
        "import", help="import your own CSV / Parquet recordings into a dataset folder",
        description="Recordings from CSV or Parquet files (one per recording, or tables with a recording column) "
                    "into MCAP files with a manifest, as the spec describes: channels, units, timing, gear train, "
                    "labels (docs/user-guide.md, 'Your own recordings').")
    p.add_argument("source", metavar="SRC", help="a .csv / .parquet file or a folder of them")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder, new or empty (required)")
    p.add_argument("--spec", required=True, metavar="SPEC.toml",
                   help="the import spec: channels and their units, timing, gear train, labels (required)")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.set_defaults(func=_cmd_import)


def add_dataset_commands(subparsers) -> argparse.ArgumentParser:
    """Add ``dataset {generate,info,verify,index,export}`` to a subparsers object; each leaf sets
    ``func`` (returns the exit code; raises ValueError on bad input)."""
    ds = subparsers.add_parser("dataset", help="generate, inspect, verify and export datasets (MCAP files)",
                               description="Datasets: one MCAP file per recording plus manifest.jsonl "
                                           "(docs/dataset-format.md).")
    sub = ds.add_subparsers(dest="dataset_command", required=True, metavar="COMMAND")

    g = sub.add_parser("generate", help="generate (or complete) the dataset of a recipe")
    g.add_argument("recipe", metavar="RECIPE.toml", help="dataset recipe, e.g. datasets/quickstart.toml")
    g.add_argument("-o", "--output", default=None, metavar="DIR", help="output folder (default data/<recipe name>)")
    where = g.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int, default=None, metavar="N",
                       help="local worker processes (default: one per CPU; 1 runs in this process)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on an existing Dask cluster, e.g. tcp://10.0.0.5:8786 (default: local processes, "
                            "see --workers)")
    g.add_argument("--overwrite", action="store_true",
                   help="replace the dataset of another recipe (or an older version of this one) in the output "
                        "folder; a folder of this recipe is always resumed (default: refuse another dataset with "
                        "exit 2)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar (default: a bar on stderr)")
    g.add_argument("--json", action="store_true", help=JSON_HELP)
    g.set_defaults(func=_cmd_generate, option_names={"out_dir": "--output"})
    _add_import_command(sub)

    for name, what, func in (("info", "what a dataset holds: counts, channels, labels, conditions", _cmd_info),
                             ("verify", "check every checksum and read every file", _cmd_verify),
                             ("index", "rebuild manifest.jsonl from the files' own metadata", _cmd_index)):
        c = sub.add_parser(name, help=what)
        c.add_argument("directory", metavar="DIR", help="a dataset folder")
        c.add_argument("--json", action="store_true", help=JSON_HELP)
        c.set_defaults(func=func)

    e = sub.add_parser("export", help="export every recording as plain files")
    e.add_argument("directory", metavar="DIR", help="a dataset folder")
    e.add_argument("--csv", action="store_true", required=True,
                   help="one CSV per recording plus recordings.csv (labels, conditions); the only format so far "
                        "(required)")
    e.add_argument("-o", "--output", default=None, metavar="DIR",
                   help="output folder, new or empty (default DIR/csv; see --overwrite)")
    add_overwrite(e, "the files in a -o folder that is not empty")
    e.add_argument("--json", action="store_true", help=JSON_HELP)
    e.set_defaults(func=_cmd_export, outputs=(Output("output", folder=True,
                                                     default=lambda args: Path(args.directory) / "csv"),))
    return ds
