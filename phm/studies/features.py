"""The feature-table job behind ``phm features``: a dataset's feature table (cached in the
dataset), optionally one side of a split that holds out whole operating conditions, the
loaded windows only and rows averaged per group (the detection study's preparation), written
to a ``.parquet`` or ``.csv`` file."""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd

from phm.diagnosis import held_out_conditions
from phm.errors import fail
from phm.features import GearTrain, feature_columns
from phm.features.aggregate import average_rows, load_gate
from phm.features.dataset import feature_table, write_feature_table

__all__ = ["feature_table_job", "SIDES"]

SIDES = ("train", "test")


def feature_table_job(dataset, output, *, window_s: float | None = None, overlap: float = 0.0,
                      gear: GearTrain | None = None, channels=None, families=None,
                      held_out: tuple[str, list[str]] | None = None, side: str | None = None,
                      min_load_a: float | None = None, average_by=None, average_n: int | None = None,
                      cache: bool = True, progress: bool | None = None) -> tuple[pd.DataFrame, dict]:
    """The feature table of the dataset folder ``dataset``, written to ``output``; in order:
    the held-out split's ``side`` (``held_out = (column, values)``: rows whose condition
    ``column`` (or ``cond_<column>``) takes one of ``values`` are the test side), the load gate
    (``load_gate``: windows with |mean i_q| >= ``min_load_a`` A) and the averaging
    (``average_rows`` by the ``average_by`` columns, in chunks of ``average_n``).

    Returns (table, summary); the summary's keys: ``rows``, ``recordings``, ``features``,
    ``output``, ``seconds``, ``dataset``, ``recorded_seconds``, ``window_s``, ``overlap``,
    ``gear``, ``gear_source``, ``cached``, ``cache``, ``held_out``, ``rows_before_gate``,
    ``rows_after_gate``, ``min_load_a``, ``average_by``, ``average_n``."""
    t0 = time.perf_counter()
    src, out = Path(dataset), Path(output)
    if not src.is_dir():
        fail("feature_table_job.dataset", str(dataset), "is not a dataset folder (a folder with manifest.jsonl)")
    if out.suffix not in (".parquet", ".csv"):
        fail("feature_table_job.output", str(output), "must end in .parquet or .csv")
    if overlap and window_s is None:
        fail("feature_table_job.overlap", overlap, "needs a window (without one each recording is one window)")
    if held_out is None and side is not None:
        fail("feature_table_job.held_out", held_out, f"must be given with side {side!r}: (column, values) to hold out")
    if held_out is not None and side is None:
        fail("feature_table_job.side", side, "must be given with held_out: 'train' or 'test', the side to keep")
    if side is not None and side not in SIDES:
        fail("feature_table_job.side", side, f"must be one of {list(SIDES)}")
    if average_n is not None and average_by is None:
        fail("feature_table_job.average_n", average_n, "needs average_by (the columns whose rows are averaged)")
    params = {k: tuple(v) for k, v in (("channels", channels), ("families", families)) if v}
    table, run = feature_table(src, gear=gear, window_s=window_s, overlap=overlap, progress=progress, cache=cache,
                               **params)
    if not len(table):
        fail("feature_table_job.dataset", str(dataset), f"gives no feature rows (no recordings, or all shorter "
                                                         f"than the window {window_s} s)")
    column = None
    if held_out is not None:
        column, values = held_out
        column = column if column in table else f"cond_{column}"
        train, test = held_out_conditions(table, column, values)
        table = (train if side == "train" else test).reset_index(drop=True)
    n_before = len(table)
    if min_load_a is not None:
        table = load_gate(table, min_load_a)
    n_gated = len(table)
    n_recordings = int(table["recording_id"].nunique())
    if average_by is not None:
        table = average_rows(table, average_by, average_n)
    if not len(table):
        fail("feature_table_job.min_load_a", min_load_a, f"leaves no row after the load gate ({n_before} rows, "
                                                         f"|mean i_q| >= {min_load_a} A: {n_gated}) and the averaging")
    path = write_feature_table(table, out)
    summary = {"rows": int(len(table)), "recordings": n_recordings, "features": len(feature_columns(table)),
               "output": str(path), "seconds": time.perf_counter() - t0, "dataset": str(src),
               "recorded_seconds": run.get("recorded_seconds"), "window_s": window_s, "overlap": overlap,
               "gear": run.get("gear"), "gear_source": run.get("gear_source", "given"),
               "cached": bool(run.get("cached")), "cache": run.get("cache"),
               "compute_seconds": run.get("seconds"),
               "held_out": None if held_out is None else {"column": column, "values": held_out[1], "side": side},
               "rows_before_gate": n_before, "rows_after_gate": n_gated, "min_load_a": min_load_a,
               "average_by": average_by, "average_n": average_n}
    return table, summary
