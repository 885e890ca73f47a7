"""Prognosis study: how good must a depth observation be for the alpha-lambda target?

Simulated fleet (``phm.studies.fleet.simulate_fleet``: the calibrated ema life scenario, unit
k with the life seed of unit k of a run-to-failure recipe) observed synthetically with
Gaussian depth noise sigma every K flights, or at the run-to-failure recipe's nine life
fractions (``--recipe``); each configuration filtered by the particle filter, the UKF and the
grid-posterior reference (``phm.prognosis.oracle.GridPosterior``, the Bayes posterior of the
same prior, model and observations), and scored with ``evaluate_fleet`` (Saxena metrics,
alpha 0.2, beta 0.5, lambda 0.5, 90 % coverage). Prints one markdown row per (sigma, cadence,
filter), then the same as one wide table (metric: PF / UKF / oracle), and writes the numbers as
JSON (``--json``; ``--from-json FILE`` reprints the wide table). docs/prognosis-study.md records a
run.

Usage (one process, one thread; ~45 min for the default grid and --recipe on one shared core):

    NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 \\
        python benchmarks/bench_prognosis_study.py --units 20 --recipe --json out/prognosis-study.json
"""

import argparse
import json
import time
from pathlib import Path

from phm.prognosis.metrics import evaluate_fleet
from phm.studies.fleet import FleetObservations, design_spectrum, run_filters, simulate_fleet

#: The run-to-failure recipe's snapshot schedule (datasets/run-to-failure.toml, life_fractions).
RECIPE_LIFE_FRACTIONS = (0.0, 0.2, 0.4, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95)
COLUMNS = ("alpha_lambda_pass_fraction", "prognostic_horizon_median_fraction", "relative_accuracy_median",
           "coverage")


def study(n_units: int, sigmas_mm, cadences, filters, recipe: bool, seed: int, particles: int,
          rul_samples: int) -> list[dict]:
    t0 = time.perf_counter()
    lives = simulate_fleet(n_units, seed)
    design = design_spectrum(lives[0].scenario, seed=seed)
    print(f"{n_units} lives in {time.perf_counter() - t0:.0f} s; flights to failure "
          f"{sorted(round(r.flights_to_failure) for r in lives)}", flush=True)
    schedules = [(f"every {k:g}", {"every_n_flights": k}) for k in cadences]
    if recipe:
        schedules.append(("recipe (9 snapshots)", {"life_fractions": RECIPE_LIFE_FRACTIONS}))
    rows = []
    print("| sigma [mm] | observed | filter | alpha-lambda pass | PH median | RA median | coverage 90 % | s |")
    print("|---|---|---|---|---|---|---|---|")
    for sigma in sigmas_mm:
        for label, sched in schedules:
            obs = FleetObservations.from_life_results(lives, sigma * 1e-3, seed=seed, **sched)
            for f in filters:
                t1 = time.perf_counter()
                preds = run_filters(obs, f, n_particles=particles, seed=seed, design=design,
                                    n_rul_samples=rul_samples)
                summary = evaluate_fleet(preds, f)["summary"]
                row = {"sigma_mm": sigma, "observed": label, "filter": f, "seconds": time.perf_counter() - t1,
                       **{k: summary[k] for k in COLUMNS}, "n_units": summary["n_units"],
                       "alpha_lambda_mass_median": summary["alpha_lambda_mass_median"]}
                rows.append(row)
                print(f"| {sigma:g} | {label} | {f} | " + " | ".join(
                    "n/a" if row[k] is None else f"{row[k]:.2f}" for k in COLUMNS) + f" | {row['seconds']:.0f} |",
                    flush=True)
    return rows


def wide_table(rows: list[dict]) -> str:
    """Markdown: one row per (sigma, observed), each metric as PF / UKF / oracle."""
    filters = list(dict.fromkeys(r["filter"] for r in rows))
    heads = {"alpha_lambda_pass_fraction": "alpha-lambda pass", "prognostic_horizon_median_fraction": "PH median",
             "relative_accuracy_median": "RA median", "coverage": "coverage 90 %"}
    out = ["| sigma [mm] | observed | " + " | ".join(f"{h} ({' / '.join(filters)})" for h in heads.values()) + " |",
           "|---|---|" + "---|" * len(heads)]
    for key in dict.fromkeys((r["sigma_mm"], r["observed"]) for r in rows):
        by = {r["filter"]: r for r in rows if (r["sigma_mm"], r["observed"]) == key}
        cells = [" / ".join("n/a" if by.get(f, {}).get(k) is None else f"{by[f][k]:.2f}" for f in filters)
                 for k in heads]
        out.append(f"| {key[0]:g} | {key[1]} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--units", type=int, default=20)
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.01, 0.03, 0.1, 0.3], help="depth noise [mm]")
    ap.add_argument("--cadences", type=float, nargs="*", default=[1, 5, 20], help="flights between observations")
    ap.add_argument("--filters", nargs="+", default=["pf", "ukf", "oracle"])
    ap.add_argument("--recipe", action="store_true", help="also observe at the recipe's 9 life fractions")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--rul-samples", type=int, default=1000)
    ap.add_argument("--json", default=None, help="write the rows to this JSON file")
    ap.add_argument("--from-json", default=None, help="only print the wide table of a previous run's JSON")
    args = ap.parse_args()
    if args.from_json:
        print(wide_table(json.loads(Path(args.from_json).read_text())))
        return
    rows = study(args.units, args.sigmas, args.cadences, args.filters, args.recipe, args.seed, args.particles,
                 args.rul_samples)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=1))
    print(wide_table(rows))


if __name__ == "__main__":
    main()
