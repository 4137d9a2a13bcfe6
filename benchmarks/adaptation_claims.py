"""The iLQG-LD reproduction claims R1, R3, R4 over seeds and field sizes.

The claims are those of the iLQG-LD papers' abstracts (Mitrovic, Klanke & Vijayakumar
2008, 2010): iLQG-LD matches iLQG's accuracy (R1) and compensates a dynamic perturbation
online (R3), and removing the field leaves an aftereffect (R4). The numeric pass
criteria below are project choices, not values from the papers.

Runs the default adaptation study (Kawato arm, constant perpendicular field,
the ``gp-lwpr`` learner) for several (seed, field magnitude) pairs and prints one JSON object with,
per run, the figures the claims are judged on and whether each criterion
holds, plus the range of every figure over the runs:

- R1: last baseline trial's executed cost / analytic-plan cost (<= 1.05) and
  endpoint error (<= 1 cm);
- R3: first field trial's oracle gap (>= 1 cm) and endpoint error (>= 3 x the
  last baseline trial's); last field trial's oracle gap / first field trial's
  (<= 0.25), endpoint error (<= 5 mm), cost / oracle cost (<= 1.1);
- R4: first washout trial's deviation from the null-field path (opposite sign
  to the first field trial's, |.| >= 1 cm) and the last washout trial's
  deviation / the first's (<= 0.3 in magnitude).

This is a measurement, not a timing; each run is a full adaptation study, one point of
a sweep (``scenarios.run_sweep``, zip mode over ``seed`` and ``field``) run on a Dask
LocalCluster with one thread per worker (``--workers``, default the CPU count; 0 runs
them in this process). The point folders are kept in ``--out`` (default: a temporary
folder, removed afterwards); the claims come from ``scenarios.sweep_claims``, which
judges every point with ``scenarios.claim_figures``. The slow tests in
``tests/test_adaptation.py`` assert the same criteria.

Usage: ``python benchmarks/adaptation_claims.py [--seeds 0 1 2] [--forces 2 1.5 3]
[--learner KIND | --study lwpr_adaptation | prior_adaptation | plant_derivatives]
[--workers N] [--out DIR]``
(every seed at the first force, then
seed ``seeds[0]`` at the other forces; ``--study`` starts from a study file or
shipped study instead of the default, e.g. ``lwpr_adaptation``, the papers'
LWPR-only learner with its trust region; ``--learner`` only swaps
``learner.kind`` and keeps the study's loop settings). A larger grid of the claims (ten
seeds, six fields, two learners) is the shipped sweep file
``scenarios/studies/claims_sweep.toml``.
"""
from __future__ import annotations

import argparse
import json
import sys
import warnings


def claims_sweep(seeds, forces, learner=None, study=None):
    """The benchmark's points as a zip sweep: every seed at ``forces[0]``, then
    ``seeds[0]`` at the other forces."""
    from scenarios import Sweep
    from scenarios._study import read_study_dict
    from scenarios._sweep import resolve_study_path

    pairs = [(s, forces[0]) for s in seeds] + [(seeds[0], f) for f in forces[1:]]
    base = read_study_dict(resolve_study_path(study or "default_adaptation"))
    settings = {} if learner is None else {"learner.kind": learner}
    axes = (("seed", tuple(s for s, _ in pairs)),
            ("field", tuple(f"constant:{f:g}" for _, f in pairs)))
    return Sweep(base=base, settings=settings, axes=axes, mode="zip",
                 source=study or "default_adaptation")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--forces", type=float, nargs="+", default=[2.0, 1.5, 3.0])
    parser.add_argument("--learner", default=None,
                        help="learner.kind to use instead of the default (e.g. lwpr)")
    parser.add_argument("--study", default=None,
                        help="study file or shipped study name to start from instead of the "
                             "default (e.g. prior_adaptation)")
    parser.add_argument("--workers", type=int, default=None,
                        help="LocalCluster worker processes (default: the CPU count; 0: run "
                             "in this process)")
    parser.add_argument("--out", default=None,
                        help="sweep folder to keep (and resume); default a temporary folder")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")

    import tempfile
    from pathlib import Path

    import scenarios

    sweep = claims_sweep(args.seeds, args.forces, args.learner, args.study)
    with tempfile.TemporaryDirectory(prefix="adaptation-claims-") as tmp:
        out = Path(args.out) if args.out is not None else Path(tmp)
        report = scenarios.run_sweep(sweep, out, workers=args.workers, progress=False,
                                     say=lambda text: print(text, file=sys.stderr))
        if report["failed"]:
            raise SystemExit(f"points failed: {report['failed']} (see {out}/points/<id>/"
                             f"error.json)")
        by_id = {p["id"]: p for p in scenarios.sweep_claims(out)["points"]}
    runs = []
    for point in sweep.points:
        claims = {k: v for k, v in by_id[point.id].items() if k not in ("id", "axes")}
        runs.append({"seed": point.study.seed, "force_n": point.study.field.magnitude,
                     "learner": point.study.learner.kind, **claims})
    keys = [k for k in runs[0] if k not in ("seed", "force_n", "learner", "holds")]
    summary = {k: [min(r[k] for r in runs), max(r[k] for r in runs)] for k in keys}
    holds = {k: sum(r["holds"][k] for r in runs) for k in runs[0]["holds"]}
    print(json.dumps({"runs": runs, "range": summary, "holds_in_runs": holds,
                      "n_runs": len(runs)}, indent=2))


if __name__ == "__main__":
    main()
