"""The ``dmp-cosim`` command line: a thin shell over the Python API of ``co_sim``."""

from __future__ import annotations

import argparse
import json
import sys
from importlib import metadata
from pathlib import Path

from fmu_sources.interface import catalogue

#: bench fmu's target: an FMU's step within this many us of pythonfmu's floor plus its Pinocchio calls
FMU_MARGIN_US = 6.0


def _cmd_demo(args) -> int:
    from co_sim.paper.demo import run_demo

    result = run_demo(args.out)
    print(json.dumps(result, indent=2))
    return 0


def _cmd_bench(args) -> int:
    from co_sim.bench import benchmarks as bench
    from fmu_sources.compiled.jit import cache_root

    if args.what == "fmu":
        print(f"best and median of 10 runs of {args.steps} steps")
        floors = {kind: bench.bench_call_floor(14, 24, steps=args.steps, kind=kind) for kind in bench.NO_OP_KINDS}
        floor = floors["pythonfmu"]["best"]
        results = bench.bench_fmus(args.fmu_dir, steps=args.steps, progress=lambda m: None)
        print(f"{'':34s} {'us per 1 ms step':>17s} {'median':>7s} {'Pinocchio':>10s} {'over floor + Pinocchio':>23s}")
        for name, us in results.items():
            pin_us = bench.pinocchio_calls(name)["us"] if catalogue.fmu(name).robot else 0.0
            over = us["best"] - floor - pin_us
            verdict = "ok" if over <= FMU_MARGIN_US else "over"
            print(
                f"{name:34s} {us['best']:17.2f} {us['median']:7.2f} {pin_us:10.2f} {over:16.2f} us"
                f" (target <= {FMU_MARGIN_US:.0f}: {verdict})"
            )
        print("no-op FMUs of the controller's sizes (14 inputs, 24 outputs): the FMI layer's own cost")
        for kind, label, what in (
            ("pythonfmu", "  pythonfmu floor (pythonfmu's binary)", "a plain no-op slave: the floor above"),
            ("layer", "  dmp-cosim layer, plain slave", "the same slave, values copied"),
            ("layer+skin", "  dmp-cosim layer + project skin", "a no-op core: the path every FMU takes"),
        ):
            us = floors[kind]
            print(f"{label:40s} {us['best']:8.2f} us per 1 ms step (median {us['median']:6.2f}; {what})")
        print("where CoupledDmpController_panda's time goes:")
        skin = bench.bench_skin(14, 24, steps=args.steps)
        label = "  project skin (no-op core, no FMI)"
        print(f"{label:40s} {skin:8.2f} us per 1 ms step (the skin's fmi_refresh + fmi_do_step, in Python)")
        core = bench.bench_controller_core("panda", steps=args.steps)
        label = "  controller core (outputs + step, no FMI)"
        print(f"{label:40s} {core['best']:8.2f} us per 1 ms step (median {core['median']:6.2f})")
        calls = bench.pinocchio_calls("CoupledDmpController_panda")
        listed = ", ".join(f"{n:g} {key}" for key, n in calls["per_step"].items())
        label = "  of which Pinocchio calls"
        print(f"{label:40s} {calls['us']:8.2f} us per 1 ms step ({listed})")
        print(f"machine calibration: one small numpy call {bench.numpy_call_us():8.2f} us (np.add of two 3-vectors)")
    if args.what == "start":
        print("seconds from instantiate to the end of the first doStep, plain fmpy host, each in a new process:")
        print(f"{'':34s} {'first (cores compile)':>22s} {'later (cache loaded)':>21s}")
        for name, r in bench.bench_instantiation(args.fmu_dir, progress=lambda m: None).items():
            print(f"{name:34s} {r['first_s']:20.2f} s {r['later_s']:19.2f} s")
        print(f"compiled cores are cached in {cache_root()} (DMP_COSIM_CACHE to move it)")
    if args.what == "cosim" and args.standalone:
        repeats = 3
        runs = bench.bench_hosts(args.fmu_dir, args.standalone_dir, repeats, progress=lambda m: None)
        _print_bench_hosts(runs, repeats)
        print(f"machine calibration: one small numpy call {bench.numpy_call_us():8.2f} us (np.add of two 3-vectors)")
    if args.what == "cosim" and not args.standalone:
        runs = bench.bench_cosim(args.fmu_dir, progress=lambda m: None)
        for name, r in runs.items():
            target = 30 if name == "paper-bounded" else 15
            print(
                f"{name:20s} {r['simulated_s']:4.0f} s simulated: co-simulation {r['cosim_rtf']:6.1f} x real time"
                f" (target >= {target}), in-process {r['inprocess_rtf']:6.1f} x,"
                f" co-sim / in-process time {r['cosim_over_inprocess']:.2f}"
            )
        print(
            "(the second run of each; the first run of a process also loaded the compiled cores: "
            + ", ".join(f"{name} {r['first_run_extra_s']:+.2f} s" for name, r in runs.items())
            + ")"
        )
        print(f"machine calibration: one small numpy call {bench.numpy_call_us():8.2f} us (np.add of two 3-vectors)")
    if args.what == "dmp":
        r = bench.bench_dmp(steps=args.steps)
        print(
            f"coupled 3-D DMP online step (evaluate + step): {r['online_step_us']:8.2f} us"
            f" (median {r['online_step_median_us']:.2f})   (target <= 3 us)"
        )
        print(f"  of which step only:                          {r['step_only_us']:8.2f} us")
        print(f"learning a 1000-sample demo, 30 kernels, LS:   {r['learn_1000_samples_ms']:8.3f} ms")
        print(f"learning a 1000-sample demo, 30 kernels, LWR:  {r['learn_1000_samples_lwr_ms']:8.3f} ms")
        print(f"machine calibration: one small numpy call      {r['numpy_call_us']:8.2f} us (np.add of two 3-vectors)")
    if args.what == "standalone":
        print("the plain C FMI driver over each model's cross-check inputs (1000 steps of 1 ms), linux64:")
        print(f"{'':34s} {'standalone':>11s} {'Python':>9s} {'ratio':>6s} (target <= 0.20)   start: standalone  Python")
        for name, r in bench.bench_standalone(args.fmu_dir, args.standalone_dir, progress=lambda m: None).items():
            print(
                f"{name:34s} {r['standalone_step_us']:8.2f} us {r['python_step_us']:6.2f} us {r['ratio']:6.3f}"
                f"{'':21s}{r['standalone_start_ms']:8.2f} ms {r['python_start_ms']:7.0f} ms (target <= 10 ms)"
            )
        print("(a step: fmi2SetReal of the inputs, fmi2DoStep, fmi2GetReal of the outputs; best of 5 runs)")
    if args.what == "sweep":
        from co_sim.sweep import bench_lines, bench_sweep

        print("\n".join(bench_lines(bench_sweep(args.fmu_dir))))
    return 0


def _print_bench_hosts(runs: dict, repeats: int) -> None:
    """bench cosim --standalone: the stepping seconds and real-time factors of bench_hosts, and the ratios."""
    hosts = (("master", "the master"), ("ecos", "Ecos"), ("ecos_no_csv", "Ecos --noCsv"), ("libcosim", "libcosim"))
    print(f"stepping time of each host (start-up excluded), proposed scheme: s, x real time; fastest of {repeats} runs")
    for name, r in runs.items():
        print(f"{name} ({r['simulated_s']:g} s simulated, every host at step {r['step_s'] * 1e3:g} ms):")
        print(f"{'':18s}" + "".join(f"{label:>22s}" for _, label in hosts))
        for flavour in ("python", "standalone"):
            cells = "".join(f"{r[flavour][h]:9.3f} s {r['simulated_s'] / r[flavour][h]:8.1f} x  " for h, _ in hosts)
            print(f"  {flavour:16s}{cells}")
        q = r["ratios"]
        print(
            f"  standalone faster than Python under the master: {q['standalone_master']:.1f}x under the master"
            f" (target >= 3), {q['standalone_ecos']:.1f}x in Ecos, {q['standalone_ecos_no_csv']:.1f}x in Ecos"
            f" --noCsv, {q['standalone_libcosim']:.1f}x in libcosim (target >= 10 in one)"
        )
        print(
            f"  Python flavour slower than under the master: {q['python_ecos']:.2f}x in Ecos,"
            f" {q['python_ecos_no_csv']:.2f}x in Ecos --noCsv, {q['python_libcosim']:.2f}x in libcosim (target <= 2)"
        )
    print("(Ecos: the stepping time it logs, recording the CSV of every variable as run_ecos does, or nothing")
    print(" with --noCsv; libcosim: simulate_until alone, every output observed; the master: its second run)")


def _cmd_build(args) -> int:
    from co_sim.export.flavour import default_dir
    from co_sim.export.fmu_build import build_fmus
    from co_sim.export.targets import build_robots, robot_listing

    if args.list:
        print(robot_listing())
        return 0
    robots = build_robots(args.robot, args.ee_frame, args.name)
    out = args.out or default_dir(args.standalone, args.fmi)
    if args.standalone:
        from co_sim.export.standalone import build_standalone

        platforms = tuple(args.platform) if args.platform else None
        build_standalone(out, robots=robots, force=args.force, platforms=platforms, fmi_version=args.fmi)
        return 0
    if args.platform:
        raise ValueError("--platform is for --standalone: the Python flavour is built for this machine's Linux x86-64")
    build_fmus(out, robots=robots, force=args.force, fmi_version=args.fmi)
    return 0


def _fmu_dir(args) -> str:
    """--fmu-dir, else the flavour's folder: build/standalone with --standalone, build/fmus without."""
    from co_sim.export.flavour import default_dir

    return args.fmu_dir or str(default_dir(args.standalone, getattr(args, "fmi", 2)))


def _add_fmi(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--fmi", type=int, choices=(2, 3), default=2,
        help="the FMI standard of the FMUs: 2 (FMI 2.0, default) or 3 (FMI 3.0: vectors as arrays; build/fmi3/...)",
    )  # fmt: skip


def _add_flavour(parser: argparse.ArgumentParser, fmi: bool = True) -> None:
    """--fmu-dir, --standalone and (``fmi``) --fmi, for the commands that run or export the FMUs."""
    parser.add_argument(
        "--fmu-dir",
        default=None,
        help="where the FMUs are built (default: build/fmus; build/standalone; build/fmi3/fmus, build/fmi3/standalone)",
    )
    parser.add_argument(
        "--standalone", action="store_true", help="with the standalone FMUs (plain C, built into build/standalone)"
    )
    if fmi:
        _add_fmi(parser)


def _cmd_run(args) -> int:
    from co_sim.simulation.scenario_run import run_scenario
    from co_sim.simulation.system import parse_assignment

    overrides = dict(parse_assignment(text) for text in args.set or [])
    result = run_scenario(
        args.scenario, args.out, overrides, fmu_dir=_fmu_dir(args), plots=not args.no_plots,
        standalone=args.standalone, fmi_version=args.fmi,
    )  # fmt: skip
    shown = {k: result[k] for k in ("scenario", "out", "files", "schemes")}
    print(json.dumps(shown, indent=2))
    return 0


def _cmd_reproduce(args) -> int:
    from co_sim.paper.reproduce import reproduce, where_outputs_went

    result = reproduce(
        args.out, fmu_dir=_fmu_dir(args), ablation=args.ablate, standalone=args.standalone, fmi_version=args.fmi
    )
    print(Path(result["summary"]).read_text())
    print(where_outputs_went(result))
    return 0 if result["accepted"] else 1


def _cmd_modes(args) -> int:
    from co_sim.paper.loop_modes import predicted_modes
    from co_sim.simulation.scenarios import load_scenario
    from co_sim.simulation.system import parse_assignment

    scenario = load_scenario(args.scenario)
    overrides = dict(parse_assignment(text) for text in args.set or [])
    schemes = [args.scheme] if args.scheme else list(scenario.schemes)
    for scheme in schemes:
        system = scenario.scheme_system(scheme, overrides)
        at = system.stop_time if args.at is None else args.at
        modes = predicted_modes(system, at=at)
        where = f"at t = {at:g} s (h = {system.step_size:g} s)"
        print(f"{scenario.name} {scheme}: oscillatory modes of the linearised loop {where}")
        for mode in modes[: args.count]:
            envelope = f"envelope time constant {mode.time_constant_s:7.3f} s"
            print(f"  zeta {mode.zeta:6.3f}   {mode.frequency_hz:8.3f} Hz   {envelope}")
        if not modes:
            print("  none that rings for longer than 0.1 s")
    return 0


def _cmd_sweep(args) -> int:
    from co_sim.sweep import run_sweep

    if args.dry_run:
        from co_sim.export.fmu_build import build_fmus
        from co_sim.simulation.scenario_run import robots_of
        from co_sim.simulation.scenarios import load_scenario
        from co_sim.sweep.plan import plan_sweep
        from co_sim.sweep.spec import load_spec

        spec = load_spec(args.spec)
        build_fmus(args.fmu_dir, robots=robots_of(load_scenario(spec.scenario)), progress=lambda message: None)
        plan = plan_sweep(spec, args.fmu_dir)
        summary = {"spec": spec.name, "scenario": plan.scenario_name, "schemes": list(plan.schemes)}
        print(json.dumps({**summary, "cases": len(plan.cases)}, indent=2))
        return 0

    options = {"scheduler": args.scheduler, "workers": args.workers, "fmu_dir": args.fmu_dir}
    result = run_sweep(args.spec, args.out, plots=not args.no_plots, **options)
    print(json.dumps({k: v for k, v in result.items() if k != "rows"}, indent=2))
    return 0


def _overrides(args) -> dict:
    from co_sim.simulation.system import parse_assignment

    return dict(parse_assignment(text) for text in args.set or [])


def _cmd_export_ssp(args) -> int:
    from co_sim.conformance.hosts import jacobi_warning
    from co_sim.system_export.ssp import export_ssp

    where = dict(fmu_dir=_fmu_dir(args), overrides=_overrides(args), standalone=args.standalone)
    path = export_ssp(args.scenario, args.scheme, args.out, **where)
    warning = jacobi_warning(args.scenario, args.scheme, **where)
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
    print(f"written: {path} (SSP 1.0, valid against the schemas fmpy ships)")
    return 0


def _cmd_export_fmu(args) -> int:
    from co_sim.system_export.system_fmu import export_fmu

    path = export_fmu(
        args.scenario,
        args.scheme,
        args.out,
        fmu_dir=_fmu_dir(args),
        overrides=_overrides(args),
        standalone=args.standalone,
    )
    from fmpy import read_model_description

    step = read_model_description(str(path)).defaultExperiment.stepSize  # the system's communication step
    print(f"written: {path} (run it: {installed_command('fmpy')} simulate {path} --output-interval {step})")
    return 0


def _cmd_check_fmu(args) -> int:
    from co_sim import conformance

    options = conformance.CheckOptions(
        fuzz=args.fuzz,
        seed=args.seed,
        timeout=args.timeout,
        workers=args.workers,
        hosts=args.hosts,
        host_runs=args.host_runs,
        strict=args.strict,
    )
    reports = conformance.check_fmus(args.paths, options)
    print(conformance.format_table(reports, hosts=args.hosts))
    failures = conformance.format_failures(reports)
    if failures:
        print(failures)
    if args.json:
        print(f"written: {conformance.write_json(reports, options, args.json)}")
    return 0 if all(r.passed for r in reports) else 1


def _cmd_replay(args) -> int:
    from co_sim.simulation.replay import parse_override, replay

    overrides = dict(parse_override(text) for text in args.set or [])
    result = replay(args.recording, args.demo, overrides, out_dir=args.out, fmu_dir=args.fmu_dir)
    print(json.dumps(result, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dmp-cosim",
        description="Build, run, sweep and check the coupled-DMP FMUs of dmp-cosim (README.md, docs/).",
    )
    parser.add_argument("--version", action="version", version=f"dmp-cosim {metadata.version('dmp-cosim')}")
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="learn a demo, run the coupled DMP against a disturbance, plot")
    demo.add_argument("--out", default="results/demo", help="output folder (default: results/demo)")
    demo.set_defaults(func=_cmd_demo)

    build = sub.add_parser("build", help="build the FMUs with pythonfmu into build/fmus (skips what is up to date)")
    build.add_argument(
        "--out",
        default=None,
        help="output folder (default: build/fmus; build/standalone with --standalone; build/fmi3/... with --fmi 3)",
    )
    robots = ", ".join(catalogue.robot_names())
    defaults = ", ".join(catalogue.DEFAULT_ROBOTS)
    build.add_argument(
        "--robot",
        action="append",
        metavar="ROBOT",
        help=f"robot to build a controller and an arm for: one of {robots}, or a URDF file path/to/robot.urdf"
        f" (with --ee-frame) (repeatable; default: {defaults})",
    )
    build.add_argument("--ee-frame", default=None, metavar="FRAME", help="the controlled frame of the URDF robot")
    build.add_argument("--name", default=None, help="the URDF robot's name (default: the file's stem)")
    build.add_argument("--list", action="store_true", help="list the robots that can be built and the FMUs")
    build.add_argument("--force", action="store_true", help="rebuild even when up to date")
    build.add_argument(
        "--standalone",
        action="store_true",
        help="build the standalone flavour: the same FMUs in plain C, no Python at run time (linux64 and win64)",
    )
    build.add_argument(
        "--platform",
        action="append",
        choices=("linux64", "win64", "x86_64-linux", "x86_64-windows"),
        help="with --standalone: the platforms to compile for, by the standard's names (FMI 2: linux64, win64;"
        " FMI 3: x86_64-linux, x86_64-windows) (repeatable; default: both)",
    )
    _add_fmi(build)
    build.set_defaults(func=_cmd_build)

    run = sub.add_parser("run", help="co-simulate a scenario (every scheme): CSV results, metrics JSON, figures")
    run.add_argument("scenario", help="a shipped scenario (paper-bounded, ...) or a scenario TOML file")
    run.add_argument("--set", action="append", metavar="Component.param=value", help="override a parameter")
    run.add_argument(
        "--out", default=None, help="output folder (default: results/SCENARIO; with --set: results/SCENARIO-set-HASH)"
    )
    _add_flavour(run)
    run.add_argument("--no-plots", action="store_true", help="skip the figures")
    run.set_defaults(func=_cmd_run)

    rep = sub.add_parser("reproduce", help="run every paper scenario and write results/paper/summary.md")
    rep.add_argument(
        "--out", default=None, help="output folder (default: results/paper, results/paper-ablate-ABLATION)"
    )
    rep.add_argument(
        "--ablate",
        choices=["coupling", "phase_stop", "compliance"],
        default=None,
        help="remove a mechanism from every scheme (the rows about it must then fail)",
    )
    _add_flavour(rep)
    rep.set_defaults(func=_cmd_reproduce)

    bench = sub.add_parser("bench", help="print micro-benchmarks")
    bench.add_argument(
        "what", choices=["dmp", "fmu", "cosim", "start", "sweep", "standalone"], help="what to benchmark"
    )
    bench.add_argument("--steps", type=int, default=5000, help="steps per timed repetition (default: 5000)")
    bench.add_argument("--fmu-dir", default="build/fmus", help="where the built FMUs are (bench fmu)")
    bench.add_argument(
        "--standalone-dir", default="build/standalone", help="where the standalone FMUs are (bench standalone)"
    )
    bench.add_argument(
        "--standalone",
        action="store_true",
        help="bench cosim: both flavours under the project's master, in Ecos and in libcosim (their SSP packages)",
    )
    bench.set_defaults(func=_cmd_bench)

    sweep = sub.add_parser("sweep", help="a parameter sweep on dask: a LocalCluster, or --scheduler ADDRESS")
    sweep.add_argument("spec", help="a sweep spec TOML, or a shipped spec (payload, frequency)")
    sweep.add_argument("--out", default=None, help="output folder (default: results/sweeps/SPEC)")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing dask scheduler (tcp://...)")
    sweep.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: the cores)")
    sweep.add_argument("--fmu-dir", default="build/fmus", help="where the FMUs are built; workers must see it")
    sweep.add_argument("--no-plots", action="store_true", help="skip the plot")
    sweep.add_argument(
        "--dry-run", action="store_true", help="check the spec against its scenario and FMUs, count the cases, run none"
    )
    sweep.set_defaults(func=_cmd_sweep)

    modes = sub.add_parser("modes", help="damping ratios and frequencies of a scenario's linearised closed loop")
    modes.add_argument("scenario", help="a shipped scenario (paper-bounded, ...) or a scenario TOML file")
    modes.add_argument("--scheme", default=None, help="one scheme (default: every scheme)")
    modes.add_argument("--at", type=float, default=None, metavar="T", help="linearise at time T (default: stop time)")
    modes.add_argument("--count", type=int, default=3, help="least-damped modes to print (default: 3)")
    modes.add_argument("--set", action="append", metavar="Component.param=value", help="override a parameter")
    modes.set_defaults(func=_cmd_modes)

    for name, what, default in (
        ("export-ssp", "an SSP 1.0 package", "build/ssp/SCENARIO.ssp"),
        ("export-fmu", "one system FMU (fmpy's container FMU)", "build/system/SCENARIO.fmu"),
    ):
        export = sub.add_parser(name, help=f"one scheme of a scenario as {what}: {default}")
        export.add_argument("scenario", help="a shipped scenario (paper-bounded, ...) or a scenario TOML file")
        export.add_argument("--scheme", default=None, help="the scheme to export (default: proposed, else the first)")
        export.add_argument("--set", action="append", metavar="Component.param=value", help="override a parameter")
        export.add_argument("--out", default=None, help=f"output file (default: {default}, SCENARIO-SCHEME for others)")
        _add_flavour(export, fmi=False)  # SSP 1.0 and fmpy's container: FMI 2.0 components
        export.set_defaults(func=_cmd_export_ssp if name == "export-ssp" else _cmd_export_fmu)

    check = sub.add_parser(
        "check-fmu", help="dynamic conformance check of FMI 2.0 and 3.0 Co-Simulation FMUs (any FMU)"
    )
    check.add_argument("paths", nargs="+", metavar="PATH", help="FMU files")
    check.add_argument("--fuzz", type=int, default=0, metavar="N", help="random call sequences per FMU (default: 0)")
    check.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the fuzz cases (default: 0)")
    check.add_argument("--hosts", action="store_true", help="also run each FMU in Ecos and libcosim")
    check.add_argument("--host-runs", type=int, default=20, metavar="N", help="runs per host (default: 20)")
    check.add_argument("--timeout", type=float, default=60.0, metavar="S", help="seconds per case (default: 60)")
    check.add_argument("--workers", type=int, default=2, help="case processes at once (default: 2)")
    check.add_argument("--json", default=None, metavar="OUT", help="write every case as JSON")
    check.add_argument(
        "--strict", action="store_true", help="fail on robustness findings too (default: only on violations)"
    )
    check.set_defaults(func=_cmd_check_fmu)

    replay = sub.add_parser("replay", help="feed a recorded robot position p(t) through the CoupledDmp FMU")
    replay.add_argument("recording", help="CSV t,p1,p2,p3 (optionally y1,y2,y3,s: compared), uniform time step")
    replay.add_argument("--demo", required=True, help="demonstration CSV t,x,y,z (the FMU's demo_file)")
    replay.add_argument("--set", action="append", metavar="NAME=VALUE", help="a CoupledDmp parameter (repeatable)")
    replay.add_argument("--out", default="results/replay", help="output folder (default: results/replay)")
    replay.add_argument("--fmu-dir", default="build/fmus", help="where the FMUs are built (default: build/fmus)")
    replay.set_defaults(func=_cmd_replay)
    return parser


def installed_command(name: str) -> str:
    """How to call the console script ``name`` of this interpreter's environment from the current
    folder: ``.venv/bin/fmpy`` when the venv is not activated, ``fmpy`` when it is on PATH."""
    import os
    import shutil

    script = Path(sys.executable).with_name(name)
    if not script.is_file() or shutil.which(name) == str(script):
        return name
    try:
        return os.path.relpath(script)
    except ValueError:  # another drive (Windows)
        return str(script)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:
        print(f"dmp-cosim: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dmp-cosim: interrupted (a run's output folder keeps its previous results)", file=sys.stderr)
        return 130


def console() -> None:
    """The ``dmp-cosim`` executable: :func:`main`, its exit code the process's."""
    sys.exit(main())


if __name__ == "__main__":
    console()
