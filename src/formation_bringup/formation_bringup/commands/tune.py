"""``formation tune``: choose lambda_ij, lambda_io, lambda_iv for a scenario (Algorithm 2, last step).

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import argparse
import sys

from formation_core.sweep import DEFAULT_FIRST_SEED
from formation_core.tune import (
    CLEARANCE_PENALTY,
    COLLISION_PENALTY,
    DEFAULT_MAX_EVALS,
    DEFAULT_MAXITER,
    TUNED_GAINS,
)

EPILOG = f"""\
objective (minimised, deterministic):
  J = rms_tracking_error_m
      + {COLLISION_PENALTY:g} * collisions
      + {CLEARANCE_PENALTY:g} * max(0, -min_obstacle_clearance_m)
  i.e. the RMS trajectory error |p_i - p_i*| subject to no collision and minimum
  obstacle clearance >= 0, the constraints as penalties (see formation_core.tune).
  With --seeds N: every point flies the N variants of formation sweep (seeds
  --first-seed .. +N-1, --vary) and the objective is over seeds:
  J = (100 - S) + {COLLISION_PENALTY:g} * sum of collisions
      + {CLEARANCE_PENALTY:g} * sum of max(0, -min_obstacle_clearance_m)
  with S the --objective statistic of track_accuracy_pct (mean, or pQ: the
  Q-th percentile, e.g. p10): a collision on any seed is a hard penalty.
  Search: scipy Nelder-Mead on log-gains within bounds, started from the
  scenario's own gains; the best flight seen is reported (never worse than the start).

output: a YAML snippet 'controller: {{{", ".join(f"{n}: ..." for n in TUNED_GAINS)}}}' to merge into
  the scenario's controller: mapping (to FILE, or stdout; the report then goes to stderr).
"""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tune",
        help="optimise the APF spring constants lambda_ij, lambda_io, lambda_iv of a scenario",
        description="Tune the spring constants of eq. 15 by nonlinear programming (the paper's fmincon step).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file (docs/scenarios.md)")
    p.add_argument(
        "--method", choices=("proposed", "affine"), default="proposed", help="control law (default proposed)"
    )
    p.add_argument(
        "--maxiter",
        type=int,
        default=DEFAULT_MAXITER,
        metavar="N",
        help=f"optimiser iterations (default {DEFAULT_MAXITER})",
    )
    p.add_argument(
        "--max-evals",
        type=int,
        default=DEFAULT_MAX_EVALS,
        metavar="M",
        help=f"cap on simulated flights (default {DEFAULT_MAX_EVALS})",
    )
    p.add_argument(
        "--seeds", type=int, default=None, metavar="N", help="optimise over N seeded variants (formation sweep's)"
    )
    p.add_argument(
        "--first-seed",
        type=int,
        default=DEFAULT_FIRST_SEED,
        metavar="S",
        help=f"with --seeds (default {DEFAULT_FIRST_SEED})",
    )
    p.add_argument("--vary", default=None, metavar="KEYS", help="with --seeds: the variations (default all)")
    p.add_argument(
        "--objective",
        default="mean",
        metavar="STAT",
        help="with --seeds: mean or pQ (Q-th percentile, e.g. p10) of the accuracy (default mean)",
    )
    p.add_argument("--out", metavar="FILE", default=None, help="write the YAML snippet here (default stdout)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _fmt(value: float | None, spec: str = ".3f") -> str:
    return "-" if value is None else format(value, spec)


def run(args: argparse.Namespace) -> int:
    from formation_core.scenario import load_scenario
    from formation_core.tune import controller_yaml, tune

    from formation_bringup.commands.simulate import progress_bar

    if args.maxiter < 1:
        raise ValueError(f"--maxiter: must be >= 1, got {args.maxiter}")
    if args.max_evals < 1:
        raise ValueError(f"--max-evals: must be >= 1, got {args.max_evals}")
    seeds = None
    if args.seeds is not None:
        from formation_core.sweep import parse_vary
        from formation_core.tune import parse_statistic

        if args.seeds < 1:
            raise ValueError(f"--seeds: must be >= 1, got {args.seeds}")
        if args.first_seed < 0:
            raise ValueError(f"--first-seed: must be >= 0, got {args.first_seed}")
        parse_vary(args.vary)
        try:
            parse_statistic(args.objective)
        except ValueError as exc:
            raise ValueError(f"--objective: {str(exc).split(': ', 1)[1]}") from None
        seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    elif args.vary is not None or args.objective != "mean":
        raise ValueError("--vary / --objective: only with --seeds")
    scenario = load_scenario(args.scenario)
    n = len(TUNED_GAINS)
    total = min(args.max_evals, (n + 1) + args.maxiter * (n + 2))  # Nelder-Mead's worst case per iteration
    total *= 1 if seeds is None else len(seeds)
    with progress_bar(total, f"tune {scenario.name} [{args.method}]", args.quiet, unit="flight") as bar:

        def on_eval(ev, best) -> None:
            bar.update(ev.runs)
            bar.set_postfix(best=f"{best.cost:.4g}", refresh=False)

        result = tune(
            scenario,
            args.method,
            maxiter=args.maxiter,
            max_evals=args.max_evals,
            progress=on_eval,
            seeds=seeds,
            vary=args.vary,
            statistic=args.objective,
        )

    report = sys.stderr if args.out is None else sys.stdout
    start, best = result.start, result.best
    over = "" if seeds is None else f" over seeds {seeds[0]}-{seeds[-1]} ({args.objective} accuracy)"
    flights = sum(ev.runs for ev in result.evaluations)
    print(
        f"tuned {', '.join(TUNED_GAINS)} of {scenario.name} [{args.method}]{over}: {flights} flights",
        file=report,
    )
    print(f"  optimiser: {result.message}", file=report)
    for label, ev in (("start", start), ("best", best)):
        gains = ", ".join(f"{k}={v:.6g}" for k, v in ev.gains.items())
        stat = "" if ev.accuracy_pct is None else f"  {args.objective} accuracy={ev.accuracy_pct:.2f} %"
        print(
            f"  {label:<5} J={ev.cost:.4f}{stat}  rms={_fmt(ev.rms_tracking_error_m)} m  collisions={ev.collisions}"
            f"  clearance={_fmt(ev.min_obstacle_clearance_m)} m  ({gains})",
            file=report,
        )
    over_args = "" if seeds is None else f" --seeds {len(seeds)} --first-seed {seeds[0]} --objective {args.objective}"
    comment = (
        f"formation tune {scenario.name} --method {args.method}{over_args}: J {start.cost:.6g} -> {best.cost:.6g} "
        f"(rms {_fmt(best.rms_tracking_error_m, '.6g')} m, {best.collisions} collisions)"
    )
    snippet = controller_yaml(best.gains, comment)
    if args.out is None:
        sys.stdout.write(snippet)
    else:
        with open(args.out, "w", encoding="utf-8") as handle:
            handle.write(snippet)
        print(f"wrote {args.out}", file=report)
    return 0
