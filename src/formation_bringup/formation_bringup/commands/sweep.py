"""``formation sweep``: fly N seeded variants of a scenario and report the distributions.

Variant K of the scenario sets its random start and velocity seeds to K (an explicit start or
explicit velocities are jittered instead: formation_core.sweep, "variations"); the variants of
seeds S, S+1, ..., S+N-1 are flown with each method on local worker processes (--jobs) or on a
Dask cluster (--scheduler tcp://HOST:8786). A scenario with turbulence or sensors gets their
seeds set to K too (variations turbulence, sensors).

--plant ideal (default) flies the batch simulator; --plant jsbsim (--aircraft, default c172x)
and --plant point-mass fly each variant through the whole lockstep MAVLink chain in one process
(mavlink_bridge.batch.simulate_plant: agents, bridges, MAVLink frames, the simulated vehicle),
exactly what formation simulate SCENARIO --plant jsbsim --seed K flies, with the variant's wind,
turbulence and sensor noise; its rows gain the chain's realisation metrics
(accel_realisation_*, attitude_error_*, aircraft_crashes).

Outputs in --out DIR (default runs/<scenario-name>-sweep):

* runs.csv: one row per run and method: seed, method, every metric of metrics.json and the end
  state (survivors, final_max_tracking_error_m, rejoined); appended as runs finish (an
  interrupted sweep keeps its rows), sorted by seed and method at the end;
* summary.json: per method runs, collision_free, all_rejoined (runs where every surviving
  agent ends within the tracking tolerance of its place), the distributions of
  track_accuracy_pct (median, p10, min, mean, max), min_interagent_distance_m and
  min_obstacle_clearance_m, the worst seeds, and the runs lost (worker lost or run failed);
* accuracy.png (accuracy distributions of the methods side by side) and
  worst_<method>_paths.png (the worst run's paths), unless --no-figures;
* worst/<method>-seed<K>.yaml: the worst runs' variant scenarios, each flyable as it is.

The worst seeds are printed with the command that reruns one
(formation simulate SCENARIO --method M --seed K [--plant ... --aircraft ...]).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from collections.abc import Mapping, Sequence
from typing import Any

from formation_bringup.commands.simulate import default_out_dir, plain_doc, progress_bar

DEFAULT_SEEDS = 20
CONNECT_TIMEOUT_S = 10.0
CHAIN_PLANTS = ("point-mass", "jsbsim")
"""Plants flown through the lockstep MAVLink chain (mavlink_bridge.batch), injected into formation_core.sweep."""
DEFAULT_AIRCRAFT = "c172x"


def add_parser(sub: argparse._SubParsersAction) -> None:
    from formation_core.sweep import DEFAULT_FIRST_SEED, PLANTS, VARIATIONS

    p = sub.add_parser(
        "sweep",
        help="fly N seeded variants of a scenario (local cores or a Dask cluster); distributions over seeds",
        description=plain_doc(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file (docs/scenarios.md)")
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, metavar="N", help=f"variants (default {DEFAULT_SEEDS})")
    p.add_argument(
        "--first-seed",
        type=int,
        default=DEFAULT_FIRST_SEED,
        metavar="S",
        help=f"seed of the first variant (default {DEFAULT_FIRST_SEED}); seeds S .. S+N-1",
    )
    p.add_argument(
        "--method", choices=("proposed", "affine", "both"), default="both", help="control law(s) (default both)"
    )
    p.add_argument(
        "--vary",
        default=",".join(VARIATIONS),
        metavar="KEYS",
        help="comma-separated variations: "
        + "; ".join(f"{v.name}: {v.help}" for v in VARIATIONS.values())
        + f" (default {','.join(VARIATIONS)})",
    )
    p.add_argument(
        "--plant",
        default="ideal",
        metavar="PLANT",
        help=f"plant model: {', '.join((*PLANTS, *CHAIN_PLANTS))} (default ideal); "
        + ", ".join(CHAIN_PLANTS)
        + ": the lockstep MAVLink chain in one process per run (formation simulate --plant)",
    )
    p.add_argument(
        "--aircraft",
        default=None,
        metavar="NAME",
        help=f"--plant jsbsim: JSBSim aircraft (default {DEFAULT_AIRCRAFT}; its identified airframe and "
        "autopilot gains come from scenarios/airframes/)",
    )
    p.add_argument(
        "--airframe",
        default=None,
        metavar="YAML",
        help="--plant point-mass/jsbsim: the bridge's airframe YAML (default: as formation simulate)",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="J",
        help="local worker processes (default: the number of cores; 1 runs in this process)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run on this Dask distributed scheduler instead of local processes (--jobs is then ignored)",
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=CONNECT_TIMEOUT_S,
        metavar="S",
        help=f"seconds to wait for the scheduler (default {CONNECT_TIMEOUT_S:g})",
    )
    p.add_argument("--out", metavar="DIR", default=None, help="output directory (default runs/<scenario>-sweep)")
    p.add_argument("--no-figures", action="store_true", help="do not write the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _check_args(args: argparse.Namespace) -> None:
    from formation_core.sweep import PLANTS, SweepError

    known = (*PLANTS, *CHAIN_PLANTS)
    if args.plant not in known:
        raise SweepError(f"--plant: unknown plant {args.plant!r}; known: {', '.join(known)}")
    if args.seeds < 1:
        raise SweepError(f"--seeds: must be >= 1, got {args.seeds}")
    if args.first_seed < 0:
        raise SweepError(f"--first-seed: must be >= 0, got {args.first_seed}")
    if args.jobs is not None and args.jobs < 1:
        raise SweepError(f"--jobs: must be >= 1, got {args.jobs}")
    if not args.connect_timeout > 0:
        raise SweepError(f"--connect-timeout: must be > 0, got {args.connect_timeout:g}")
    if args.aircraft is not None and args.plant != "jsbsim":
        raise SweepError(f"--aircraft: only with --plant jsbsim (got --plant {args.plant})")
    if args.airframe is not None and args.plant not in CHAIN_PLANTS:
        raise SweepError(f"--airframe: only with --plant {' or '.join(CHAIN_PLANTS)} (got --plant {args.plant})")


def chain_plant(args: argparse.Namespace, scenario_path: str) -> Any:
    """The ``formation_core.sweep.Plant`` of ``--plant point-mass|jsbsim``: the lockstep MAVLink
    chain of ``formation simulate --plant`` (the same :class:`mavlink_bridge.batch.PlantSpec`),
    each vehicle flying its variant's environment and sensors.

    Raises:
        SweepError: an unknown ``--aircraft`` (listing those JSBSim ships), an aircraft with no
            identified airframe or autopilot gains, a missing ``--airframe``.
    """
    from dataclasses import replace
    from pathlib import Path

    from formation_core.sweep import Plant, SweepError
    from mavlink_bridge.batch import REPORT_KEYS, BatchFlight
    from mavlink_bridge.vehicle import default_autopilot_gains

    from formation_bringup.commands.launch import plant_spec

    aircraft = args.aircraft or DEFAULT_AIRCRAFT
    options = f"--plant {args.plant}"
    if args.plant == "jsbsim":
        from mavlink_bridge.jsbsim_fdm import UnknownAircraft, check_aircraft

        try:
            check_aircraft(aircraft)
        except UnknownAircraft as exc:
            raise SweepError(f"--aircraft: {str(exc).removeprefix('aircraft: ')}") from None
        gains = default_autopilot_gains(aircraft)
        if not gains.is_file():
            raise SweepError(f"--aircraft: no autopilot gains {gains} for {aircraft} (write one, see docs/jsbsim.md)")
        options += f" --aircraft {aircraft}"
    if args.airframe is not None:
        if not Path(args.airframe).is_file():
            raise SweepError(f"--airframe: no such file {args.airframe}")
        options += f" --airframe {args.airframe}"
    spec = plant_spec(argparse.Namespace(fdm=args.plant, aircraft=aircraft, airframe=args.airframe), scenario_path)
    if not Path(spec.airframe).is_file():
        raise SweepError(
            f"--aircraft: no identified airframe {spec.airframe} for {aircraft} "
            f"(formation airframe identify --aircraft {aircraft} -o {spec.airframe}, or pass --airframe)"
        )
    spec = replace(spec, environment_from_scenario=True)
    return Plant(name=args.plant, fly=BatchFlight(spec), extra_keys=REPORT_KEYS, options=options)


def _prepare_out(out_dir: str) -> None:
    from formation_core.sweep import SweepError

    try:
        os.makedirs(os.path.join(out_dir, "worst"), exist_ok=True)
    except OSError as exc:
        raise SweepError(f"--out: cannot create {out_dir}: {exc.strerror or exc}") from None


def _fmt(value: Any, spec: str = ".1f") -> str:
    return "-" if value is None else format(value, spec)


def format_summary(summary: Mapping[str, Any]) -> str:
    """Markdown table of a summary.json dict, one row per method."""
    head = (
        "| method | runs | collision-free | rejoined | accuracy median / p10 / min / mean [%] "
        "| min distance median / min [m] | min clearance median / min [m] |"
    )
    lines = [head, "|---|---:|---:|---:|---:|---:|---:|"]
    for method, m in summary["methods"].items():
        acc = m["accuracy_pct"] or {}
        dist = m["min_interagent_distance_m"] or {}
        clear = m["min_obstacle_clearance_m"] or {}
        lines.append(
            f"| {method} | {m['runs']} | {m['collision_free']} | {m['all_rejoined']} | "
            f"{_fmt(acc.get('median'))} / {_fmt(acc.get('p10'))} / {_fmt(acc.get('min'))} / {_fmt(acc.get('mean'))} | "
            f"{_fmt(dist.get('median'), '.2f')} / {_fmt(dist.get('min'), '.2f')} | "
            f"{_fmt(clear.get('median'), '.2f')} / {_fmt(clear.get('min'), '.2f')} |"
        )
    return "\n".join(lines)


def rerun_command(scenario_path: str, method: str, seed: int, vary: Sequence[str], plant_options: str = "") -> str:
    """The ``formation simulate`` command line that flies variant ``seed`` with ``method``
    (``plant_options``: e.g. ``--plant jsbsim --aircraft c172x``)."""
    from formation_core.sweep import VARIATIONS

    extra = "" if tuple(vary) == tuple(VARIATIONS) else f" --vary {','.join(vary)}"
    if plant_options:
        extra += f" {plant_options}"
    return f"formation simulate {scenario_path} --method {method} --seed {seed}{extra}"


def _write_worst(job: Any, summary: Mapping[str, Any], out_dir: str, figures: bool) -> dict[str, str]:
    """Variant files of the worst runs, and (with figures) the paths of each method's worst run."""
    import yaml
    from formation_core.sweep import Task, fly, variant_mapping

    files: dict[str, str] = {}
    for method, m in summary["methods"].items():
        for k, worst in enumerate(m["worst"]):
            seed = int(worst["seed"])
            path = os.path.join(out_dir, "worst", f"{method}-seed{seed}.yaml")
            with open(path, "w", encoding="utf-8") as handle:
                yaml.safe_dump(variant_mapping(job.base, seed, job.vary), handle, sort_keys=False)
            files[f"worst/{method}-seed{seed}.yaml"] = path
            if figures and k == 0:
                from formation_core.figures import paths_figure

                _, record = fly(job, Task(seed, method))  # deterministic: the same flight as the sweep's
                fig = paths_figure(record)
                fig.suptitle(f"worst {method} run: seed {seed}", fontsize=10)
                name = f"worst_{method}_paths.png"
                fig.savefig(os.path.join(out_dir, name), dpi=110)
                files[name] = os.path.join(out_dir, name)
    return files


def run(args: argparse.Namespace) -> int:
    from formation_core.scenario import load_scenario
    from formation_core.sweep import (
        DaskRunner,
        LocalRunner,
        RunsWriter,
        SweepJob,
        parse_methods,
        parse_vary,
        summarize,
        tasks_of,
    )

    _check_args(args)
    methods = parse_methods(args.method)
    vary = parse_vary(args.vary)
    scenario = load_scenario(args.scenario)
    plant = chain_plant(args, args.scenario) if args.plant in CHAIN_PLANTS else args.plant
    job = SweepJob.of(scenario, vary, plant)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    tasks = tasks_of(seeds, methods)
    out_dir = args.out if args.out is not None else default_out_dir(scenario.name, "sweep")
    _prepare_out(out_dir)
    writer = RunsWriter(os.path.join(out_dir, "runs.csv"), job.columns)  # checks that --out can be written
    try:
        if args.scheduler is not None:
            runner: Any = DaskRunner(args.scheduler, job, timeout=args.connect_timeout)
            where = f"Dask scheduler {args.scheduler}"
        else:
            jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
            runner = LocalRunner(job, jobs)
            where = f"{jobs} local process{'es' if jobs > 1 else ''}"
    except BaseException:
        writer.close()
        raise
    lost = []
    desc = f"sweep {scenario.name} [{args.method}]"
    stop = threading.Event()
    if isinstance(runner, LocalRunner) and runner.jobs > 1:
        # Ctrl-C only asks the runner to stop between its waits (LocalRunner.outcomes)
        signal.signal(signal.SIGINT, lambda signum, frame: stop.set())
    try:
        with runner, progress_bar(len(tasks), desc, args.quiet, unit="run") as bar:
            outcomes = runner.outcomes(tasks, stop) if isinstance(runner, LocalRunner) else runner.outcomes(tasks)
            for outcome in outcomes:
                if outcome.row is not None:
                    writer.append(outcome.row)
                else:
                    lost.append(outcome)
                bar.update(1)
    except KeyboardInterrupt:
        writer.close()
        print(
            f"formation sweep: interrupted; {len(writer.rows)} of {len(tasks)} runs kept in {writer.path}",
            file=sys.stderr,
        )
        # The rows are written and the workers terminated; concurrent.futures' exit hook would
        # still join the pool's manager thread, which can wait on the killed workers' queue for a
        # long time: leave at once.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    rows = writer.finish()
    summary = summarize(
        rows, methods, scenario=scenario.name, seeds=seeds, vary=vary, plant=args.plant, lost=lost
    ).as_dict()
    summary["runner"] = where
    with open(os.path.join(out_dir, "summary.json"), "w", encoding="utf-8") as handle:
        json.dump(summary, handle, indent=1)
        handle.write("\n")
    files = ["runs.csv", "summary.json"]
    if not args.no_figures and rows:
        from formation_core.figures import sweep_accuracy_figure

        accuracy = {m: [r["track_accuracy_pct"] for r in rows if r["method"] == m] for m in methods}
        notes = {
            m: f"{s['collision_free']} collision-free, {s['all_rejoined']} rejoined"
            for m, s in summary["methods"].items()
        }
        fig = sweep_accuracy_figure(accuracy, f"{scenario.name}: seeds {seeds[0]}-{seeds[-1]}", notes)
        fig.savefig(os.path.join(out_dir, "accuracy.png"), dpi=110)
        files.append("accuracy.png")
    files += sorted(_write_worst(job, summary, out_dir, not args.no_figures))

    print(
        f"scenario {scenario.name}, {len(seeds)} seeds ({seeds[0]}-{seeds[-1]}), vary {','.join(vary)}, "
        f"plant {job.model.options.removeprefix('--plant ') if job.model is not None else args.plant}, on {where}"
    )
    print(format_summary(summary))
    for method, m in summary["methods"].items():
        if not m["worst"]:
            continue
        named = ", ".join(
            f"{w['seed']} ({w['track_accuracy_pct']:.1f} %, {w['collisions']} collisions"
            + ("" if w["rejoined"] else ", not rejoined")
            + ")"
            for w in m["worst"]
        )
        print(f"worst {method} seeds: {named}")
        options = job.model.options if job.model is not None else ""
        print(f"  rerun: {rerun_command(args.scenario, method, m['worst'][0]['seed'], vary, options)}")
    for item in summary["lost"]:
        print(f"lost: seed {item['seed']} [{item['method']}]: {item['error']}")
    print(f"wrote {out_dir}/ ({', '.join(files)})")
    return 0
