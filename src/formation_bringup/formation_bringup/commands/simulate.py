"""``formation simulate``: fly one scenario with the batch simulator and write its outputs.

Outputs in ``--out DIR`` (default ``runs/<scenario-name>-<method>``):

* ``metrics.json``: :func:`formation_core.metrics.compute_metrics` plus ``scenario``,
  ``method`` and ``agents`` (written by ``metrics_json``);
* ``trajectory.npz``: the whole FlightRecord (``formation_core.record_io``);
* ``<figure>.png``: the figures of ``formation_core.figures`` (paper Figs. 7-10), unless
  ``--no-figures``.

``--seed K`` flies variant K of the scenario, the run ``formation sweep`` calls seed K: its
random start and velocity seeds set to K, or an explicit start / explicit velocities jittered
(``formation_core.sweep``; ``--vary`` picks the variations, default all). Default DIR then
``runs/<scenario-name>-<method>-seed<K>``.

Equations are those of "Affine Formation Maneuver Control for Multi-Agent Based on Optimal
Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass, replace
from typing import Any

from formation_bringup.report import SUMMARY_ROWS, format_metrics  # noqa: F401  (re-exported: one formatter)

METHOD_CHOICES = ("proposed", "affine")


@dataclass(frozen=True)
class RunOutput:
    """What :func:`run_scenario` produced."""

    record: Any
    metrics: dict[str, Any]
    out_dir: str
    files: dict[str, str]


def plain_doc(doc: str | None) -> str:
    """A module docstring without its reST markup, for --help."""
    return (doc or "").replace("``", "").replace(":func:", "").replace("`", "")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="fly a scenario with the batch simulator; write metrics, trajectory and figures",
        description=plain_doc(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file (docs/scenarios.md)")
    p.add_argument(
        "--method", choices=METHOD_CHOICES, default=None, help="control law (default: the scenario's method_default)"
    )
    p.add_argument("--out", metavar="DIR", default=None, help="output directory (default runs/<scenario>-<method>)")
    p.add_argument(
        "--seed", type=int, default=None, metavar="K", help="fly variant K (the run formation sweep calls seed K)"
    )
    p.add_argument(
        "--vary", default=None, metavar="KEYS", help="with --seed: the variations (default all, as formation sweep)"
    )
    p.add_argument("--no-figures", action="store_true", help="do not write the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--backend",
        choices=("compiled", "numpy"),
        default=None,
        help="batch simulator backend (default: compiled when the kernels fly the scenario, else numpy; compiled "
        "refuses, naming why, what only numpy flies: sensors, 3-D, D19, D22; both give the same record)",
    )
    p.add_argument(
        "--plant",
        choices=("ideal", "point-mass", "jsbsim"),
        default="ideal",
        help="ideal: the agents' double integrators (default); point-mass / jsbsim: the lockstep MAVLink chain "
        "in one process (bridges, MAVLink frames, simulated vehicles: eqs. 1-2, or JSBSim --aircraft with its "
        "autopilot), the same code and results as formation launch --plant mavlink --fdm ...",
    )
    p.add_argument("--aircraft", default="c172x", help="--plant jsbsim: JSBSim aircraft (default c172x)")
    p.add_argument("--airframe", default=None, help="--plant point-mass/jsbsim: the bridge's airframe YAML")
    p.set_defaults(func=run)


def progress_bar(total: int, desc: str, quiet: bool, unit: str = "step") -> Any:
    """tqdm bar on stderr; redrawn at most every 0.1 s on a terminal, every 5 s in logs."""
    from tqdm import tqdm

    tty = hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        disable=quiet,
        mininterval=0.1 if tty else 5.0,
        dynamic_ncols=tty,
        leave=True,
    )


def run_scenario(
    scenario: Any,
    method: str,
    out_dir: str,
    *,
    figures: bool = True,
    quiet: bool = False,
    backend: str | None = None,
    plant: Any = None,
) -> RunOutput:
    """Simulate ``scenario`` with ``method`` and write metrics.json, trajectory.npz and figures to ``out_dir``.

    ``plant``: None flies the ideal plant (:func:`formation_core.simulator.simulate`); a
    :class:`mavlink_bridge.batch.PlantSpec` flies the lockstep MAVLink chain
    (:func:`mavlink_bridge.batch.simulate_plant`), whose realisation metrics join the report."""
    from formation_core.metrics import compute_metrics, metrics_json
    from formation_core.record_io import save_trajectory
    from formation_core.simulator import simulate

    os.makedirs(out_dir, exist_ok=True)
    extra: dict[str, Any] = {}
    with progress_bar(int(scenario.steps), f"{scenario.name} [{method}]", quiet) as bar:
        if plant is None:
            record = simulate(scenario, method=method, progress=bar.update, backend=backend)
        else:
            from mavlink_bridge.batch import simulate_plant

            record, report = simulate_plant(scenario, method, plant, progress=bar.update)
            extra = report.metrics()
    metrics = dict(compute_metrics(record))
    metrics.update(extra)
    metrics.update(scenario=scenario.name, method=method, agents=int(record.num_agents))
    files = {
        "metrics": os.path.join(out_dir, "metrics.json"),
        "trajectory": os.path.join(out_dir, "trajectory.npz"),
    }
    with open(files["metrics"], "w", encoding="utf-8") as handle:
        handle.write(metrics_json(metrics) + "\n")
    save_trajectory(record, files["trajectory"])
    if figures:
        from formation_core.figures import write_figures

        files.update(write_figures(record, out_dir))
    return RunOutput(record=record, metrics=metrics, out_dir=out_dir, files=files)


def default_out_dir(scenario_name: str, suffix: str) -> str:
    """``runs/<scenario-name>-<suffix>`` (path separators in the name replaced by ``_``)."""
    safe = scenario_name.replace(os.sep, "_").replace("/", "_") or "scenario"
    return os.path.join("runs", f"{safe}-{suffix}")


def resolve_method(scenario: Any, method: str | None) -> str:
    return method if method is not None else scenario.method_default


def run(args: argparse.Namespace) -> int:
    from formation_core.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    method = resolve_method(scenario, args.method)
    plant = None
    if args.plant != "ideal":
        from formation_bringup.commands.launch import plant_spec

        try:
            plant = plant_spec(
                argparse.Namespace(fdm=args.plant, aircraft=args.aircraft, airframe=args.airframe), args.scenario
            )
            # the vehicles fly the flown scenario's environment and sensors (with --seed K: variant K's)
            plant = replace(plant, environment_from_scenario=True)
        except ValueError as exc:
            print(f"formation simulate: error: {exc}", file=sys.stderr)
            return 2
    suffix = method if plant is None else f"{method}-{args.plant}"
    if args.seed is not None:
        from formation_core.sweep import variant

        if args.seed < 0:
            raise ValueError(f"--seed: must be >= 0, got {args.seed}")
        scenario = variant(scenario, args.seed, args.vary)
        suffix = f"{suffix}-seed{args.seed}"
    elif args.vary is not None:
        raise ValueError("--vary: only with --seed")
    out_dir = args.out if args.out is not None else default_out_dir(scenario.name, suffix)
    try:
        result = run_scenario(
            scenario, method, out_dir, figures=not args.no_figures, quiet=args.quiet, backend=args.backend, plant=plant
        )
    except (ValueError, RuntimeError) as exc:  # an unknown aircraft, a trim failure, bad gains: named
        print(f"formation simulate: error: {exc}", file=sys.stderr)
        return 2
    seed = "" if args.seed is None else f", seed {args.seed}"
    print(f"scenario {scenario.name}{seed}, method {method}, {result.metrics['agents']} agents")
    print(format_metrics(result.metrics))
    print(f"wrote {out_dir}/ ({', '.join(sorted(os.path.basename(p) for p in result.files.values()))})")
    return 0
