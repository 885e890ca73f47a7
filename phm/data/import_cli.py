"""``phm dataset import SRC -o DIR --spec SPEC.toml [--json]``: a user's own CSV / Parquet
recordings into a dataset folder (``phm.data.importer``).

``add_import_command(dataset_subparsers)`` mounts it under ``phm dataset``; the handler returns
the exit code, and a ValueError (bad spec, bad source, a file that does not fit the spec) is
exit 2 with the message through ``phm.cliutil.run``.
"""

from __future__ import annotations

import argparse
import json

from phm.data.importer import import_recordings, load_import_spec

__all__ = ["add_import_command"]


def _lines(s: dict) -> list[str]:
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
    print(json.dumps(summary, indent=2, allow_nan=True) if args.json else "\n".join(_lines(summary)))
    return 0


def add_import_command(dataset_subparsers) -> argparse.ArgumentParser:
    """Add ``import`` to the subparsers of ``phm dataset``; the leaf sets ``func``."""
    p = dataset_subparsers.add_parser(
        "import", help="import your own CSV / Parquet recordings into a dataset folder",
        description="Recordings from CSV or Parquet files (one per recording, or tables with a recording column) "
                    "into MCAP files with a manifest, as the spec describes: channels, units, timing, gear train, "
                    "labels (docs/user-guide.md, 'Your own recordings').")
    p.add_argument("source", metavar="SRC", help="a .csv / .parquet file or a folder of them")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder (new or empty)")
    p.add_argument("--spec", required=True, metavar="SPEC.toml", help="the import spec")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.set_defaults(func=_cmd_import)
    return p
