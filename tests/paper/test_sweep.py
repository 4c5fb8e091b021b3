"""Parameter sweeps on dask.distributed (``dmp-cosim sweep``): specs, cases, failures, a killed worker.

Every sweep runs in subprocesses (the CLI, ``dask scheduler``, ``dask worker``), as a sweep runs for
real; this process neither runs FMUs nor hosts dask.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from co_sim.sweep import (
    METRICS,
    bench_lines,
    cases,
    linear_rms_prediction,
    load_spec,
    natural_frequencies,
    plan_sweep,
    points,
    read_table,
    reference_marks,
    spec_from_dict,
)
from tests.fmu_fixtures import FMU_DIR, ROOT, build_all

BIN = Path(sys.executable).parent

#: a small sweep: 1 s of paper-bounded, a force table the FMU rejects (no such file: the spec's values
#: are all within their bounds, so only the FMU can find it) and one that makes the arm diverge
SMALL = """
title = "small test sweep"
scenario = "paper-bounded"
schemes = ["proposed", "conventional"]
stop_time = 1.0
rms_after = 0.5

[axes]
"Disturbance.table_file" = ["", "{missing}", "{huge}"]
"Disturbance.sine_omega" = [0.785, 5.0]
"""


@pytest.fixture(scope="module", autouse=True)
def built():
    return build_all()


@pytest.fixture(scope="module")
def small_spec(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "small.toml"
    huge = path.with_name("huge.csv")
    huge.write_text("t,Fx,Fy,Fz\n0,0,0,1e300\n1,0,0,1e300\n")
    path.write_text(SMALL.replace("{missing}", str(path.with_name("missing.csv"))).replace("{huge}", str(huge)))
    return path


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "co_sim.cli", *args]


@pytest.fixture(scope="module")
def reference(small_spec, tmp_path_factory) -> Path:
    """The small sweep run once through the CLI on a LocalCluster of 2 worker processes."""
    out = tmp_path_factory.mktemp("reference")
    command = _cli("sweep", str(small_spec), "--out", str(out), "--workers", "2", "--fmu-dir", str(FMU_DIR))
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    (out / "stdout.txt").write_text(done.stdout)
    (out / "stderr.txt").write_text(done.stderr)
    return out


def _doc(**extra) -> dict:
    doc = {"scenario": "paper-bounded", "axes": {"Disturbance.sine_omega": [1.0, 2.0]}}
    doc.update(extra)
    return doc


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"axes": {"Disturbance.sine_omega": [1.0]}}, "scenario"),
        (_doc(axes={}), "axes"),
        (_doc(color="red"), "unknown key 'color'"),
        (_doc(axes={"sine_omega": [1.0]}), "axes.'sine_omega'"),
        (_doc(axes={"Disturbance.sine_omega": []}), r"axes.'Disturbance.sine_omega'.values"),
        (_doc(axes={"Disturbance.sine_omega": {"start": 1.0, "stop": 2.0}}), "'start', 'stop', 'num'"),
        (_doc(axes={"Disturbance.sine_omega": {"start": 0.0, "stop": 2.0, "num": 3, "scale": "log"}}), "log scale"),
        (_doc(axes={"Disturbance.sine_omega": {"start": 1, "stop": 2, "num": 3, "scale": "cubic"}}), "scale"),
        (_doc(axes={"Disturbance.sine_omega": {"start": 1, "stop": 2, "num": 2.5}}), "num: must be an integer"),
        (_doc(sampling={"method": "random", "samples": 3}), "'seed'"),
        (_doc(sampling={"method": "latin"}), "sampling.method"),
        (_doc(sampling={"method": "grid", "seed": 1}), "for method 'random'"),
        (_doc(stop_time=-1.0), "stop_time"),
        (_doc(stop_time=2.0, rms_after=3.0), "rms_after"),
        (_doc(plot={"x": "Arm.payload_mass"}), "plot.x"),
        (_doc(plot={"y": ["speed"]}), "unknown metric 'speed'"),
        (_doc(set={"Disturbance.sine_omega": 1.0}), "also in [set]"),
    ],
)
def test_a_bad_spec_is_a_value_error_naming_the_key(doc, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("(", r"\(")):
        spec_from_dict(doc, name="bad")


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (_doc(axes={"Arm.payload_mas": [1.0]}), "Arm_cartesian3 has no parameter 'payload_mas'"),
        (_doc(axes={"Controller.K_d[4]": [1.0]}), r"has 3 elements, not \[4\]"),
        (_doc(axes={"Robot.K_d": [1.0]}), "no component 'Robot'"),
        (_doc(axes={"Arm.p": [1.0]}), "is an output, not a parameter"),
        (_doc(axes={"Controller.n_kernels": {"start": 10, "stop": 30, "num": 3}}), "Integer parameter"),
        (_doc(schemes=["stiff"]), "no scheme 'stiff'"),
        (_doc(set={"Disturbance.F1": [0.0, 0.0, 0.0]}), "Disturbance has no parameter 'F1'"),
    ],
)
def test_a_spec_that_does_not_fit_its_scenario_or_fmus_is_a_value_error(doc, message):
    with pytest.raises(ValueError, match=message):
        plan_sweep(spec_from_dict(doc, name="bad"), FMU_DIR)


def test_grid_cases_are_the_product_of_the_axes_times_the_schemes():
    spec = spec_from_dict(
        _doc(
            axes={
                "Disturbance.sine_omega": {"start": 0.1, "stop": 10.0, "num": 3, "scale": "log"},
                "Arm.payload_mass": [0, 1],
            }
        )
    )
    assert [p[0] for p in points(spec)] == pytest.approx([0.1, 0.1, 1.0, 1.0, 10.0, 10.0])
    assert [p[1] for p in points(spec)] == [0, 1, 0, 1, 0, 1]
    c = cases(spec, ("proposed", "conventional"))
    assert [x.case for x in c] == list(range(12))
    assert [(x.point, x.scheme) for x in c[:3]] == [(0, "proposed"), (0, "conventional"), (1, "proposed")]


def test_random_cases_are_reproducible_from_the_seed():
    def spec(seed):
        axes = {"Disturbance.sine_omega": {"low": 0.1, "high": 20.0, "scale": "log"}, "Controller.K_d": [100.0, 200.0]}
        return spec_from_dict(_doc(axes=axes, sampling={"method": "random", "samples": 50, "seed": seed}))

    a, b, c = points(spec(7)), points(spec(7)), points(spec(8))
    assert a == b and a != c and len(a) == 50
    assert all(0.1 <= w <= 20.0 and k in (100.0, 200.0) for w, k in a)
    assert {k for _, k in a} == {100.0, 200.0}


def test_a_vector_parameter_takes_a_number_for_every_element_or_one_element():
    spec = spec_from_dict(_doc(axes={"Controller.K_d": [200.0], "Disturbance.sine_A[3]": [0.5]}))
    plan = plan_sweep(spec, FMU_DIR)
    system = plan.system(plan.cases[0])
    assert system.component("Controller").parameters["K_d"] == [200.0, 200.0, 200.0]
    assert system.component("Disturbance").parameters["sine_A"] == [0.2, 0.2, 0.5]  # paper-bounded's A, z replaced
    assert system.component("Controller").parameters["coupling"] is True  # the scheme's override stays


def test_shipped_specs_sweep_payload_and_frequency_with_both_schemes():
    payload, frequency = load_spec("payload"), load_spec("frequency")
    for spec in (payload, frequency):
        assert spec.schemes == ("proposed", "conventional")
    masses = [p[0] for p in points(payload)]
    assert masses[0] == 0.0 and masses[-1] == 2.0 and len(masses) >= 11
    omegas = [p[0] for p in points(frequency)]
    assert omegas[0] == pytest.approx(0.1) and omegas[-1] == pytest.approx(20.0)
    ratios = [b / a for a, b in zip(omegas, omegas[1:])]
    assert max(ratios) == pytest.approx(min(ratios))  # log-spaced
    plan = plan_sweep(frequency, FMU_DIR)
    wn = natural_frequencies(plan.base["proposed"])  # paper Sec. III-A: sqrt(K_d / Lambda_d), sqrt(k) / tau
    assert wn == pytest.approx({"omega_n1": 10.0, "omega_n2": 10.0})
    assert [m[0] for m in reference_marks(plan)] == pytest.approx([10.0, 10.0 / math.sqrt(2)])
    assert reference_marks(plan_sweep(payload, FMU_DIR))[0][0] == pytest.approx(0.05 * 200 / 9.81)


def test_linear_analysis_predicts_the_co_simulated_error_and_where_coupling_stops_helping(tmp_path):
    """The shipped frequency spec at two frequencies, co-simulated, against eq. (17): below
    omega_n2 / sqrt(2) the proposed scheme attenuates the sinusoid, above it the conventional
    scheme's error is the smaller."""
    text = (ROOT / "co_sim" / "sweep" / "specs" / "frequency.toml").read_text()
    axis = next(line for line in text.splitlines() if line.startswith('"Disturbance.sine_omega"'))
    spec_file = tmp_path / "two-frequencies.toml"
    spec_file.write_text(text.replace(axis, '"Disturbance.sine_omega" = [1.0, 15.0]'))
    out = tmp_path / "out"
    command = _cli("sweep", str(spec_file), "--out", str(out), "--workers", "2", "--fmu-dir", str(FMU_DIR))
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    plan = plan_sweep(load_spec(spec_file), FMU_DIR)
    rms = {}
    for row in read_table(out / "cases.csv"):
        assert row["status"] == "ok", row["error"]
        omega, scheme = row["Disturbance.sine_omega"], row["scheme"]
        system = plan.base[scheme].with_parameters({"Disturbance.sine_omega": omega})
        predicted = linear_rms_prediction(system, scheme == "proposed", omega, plan.rms_after)
        rms[omega, scheme] = row["rms_tracking_error_m"]
        assert rms[omega, scheme] == pytest.approx(predicted, rel=0.02), (omega, scheme)
    assert rms[1.0, "proposed"] < 0.3 * rms[1.0, "conventional"]
    assert rms[15.0, "conventional"] < rms[15.0, "proposed"]
    assert (out / "sweep.png").stat().st_size > 10_000  # with the eq. (17) curves and the ratio panel


def test_sweep_records_failed_cases_and_goes_on(reference):
    rows = read_table(reference / "cases.csv")
    assert [r["case"] for r in rows] == list(range(12))
    by_table = {}
    for r in rows:
        by_table.setdefault(Path(r["Disturbance.table_file"] or "none").name, set()).add(r["status"])
    assert by_table == {"none": {"ok"}, "missing.csv": {"error"}, "huge.csv": {"diverged"}}
    for r in rows:
        if r["status"] == "error":
            assert "table_file" in r["error"] and "missing.csv" in r["error"]
            assert all(r[m] is None for m in METRICS)
        if r["status"] == "diverged":
            assert "non-finite" in r["error"]
        if r["status"] == "ok":
            assert r["error"] is None
            assert all(isinstance(r[m], float) for m in METRICS)
    ok = {(r["scheme"], r["Disturbance.sine_omega"]): r for r in rows if r["status"] == "ok"}
    # 1 s of paper-bounded: the proposed scheme already tracks better than the conventional
    assert ok[("proposed", 0.785)]["rms_tracking_error_m"] < ok[("conventional", 0.785)]["rms_tracking_error_m"]
    doc = json.loads((reference / "cases.json").read_text())
    assert doc["cases"][4]["status"] == "error" and doc["columns"][-1] == "error"
    run = json.loads((reference / "run.json").read_text())
    assert run["workers"] == 2 and run["status"] == {"ok": 4, "error": 4, "diverged": 4}
    assert len({c["worker"] for c in run["cases"]}) == 2  # both workers ran cases
    assert (reference / "sweep.png").stat().st_size > 10_000
    printed = json.loads((reference / "stdout.txt").read_text())
    assert printed["cases"] == 12 and printed["status"]["error"] == 4 and printed["workers"] == 2
    progress = (reference / "stderr.txt").read_text()
    assert "sweep small [" in progress and "100.0%" in progress  # the progress bar, case by case


#: runs beside the sweep with its own Client: waits for 2 workers, then on "kill" SIGKILLs a worker
#: process that has a case in progress and prints which; on "stats", each worker's FMU loads and cases
KILLER = """
import json, os, signal, sys
from distributed import Client
from co_sim.sweep import worker_stats
client = Client(sys.argv[1])
client.wait_for_workers(2, timeout=120)
print("ready", flush=True)
sys.stdin.readline()
pids, processing = client.run(os.getpid), client.processing()
victim = next(w for w, keys in processing.items() if keys)
os.kill(pids[victim], signal.SIGKILL)
print(json.dumps({"victim": victim, "pid": pids[victim], "lost": [str(k) for k in processing[victim]]}), flush=True)
sys.stdin.readline()
print(json.dumps({"pids": list(client.run(os.getpid).values()), "stats": client.run(worker_stats)}), flush=True)
client.close()
"""


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def test_a_killed_worker_loses_no_case_and_the_numbers_repeat(small_spec, reference, tmp_path):
    """The same spec again, now on an existing cluster (``dask scheduler`` + ``dask worker --nworkers 2``,
    ``dmp-cosim sweep --scheduler``), and a worker process that is running a case killed (SIGKILL)
    as soon as the first case is in: every case completes (the scheduler runs the lost ones again, on
    the other worker and on the one its nanny restarts), and the table is the first run's, byte for byte."""
    scheduler_file = tmp_path / "scheduler.json"
    out = tmp_path / "out"
    logs = {name: (tmp_path / f"{name}.log").open("w") for name in ("scheduler", "workers")}
    common = {"cwd": ROOT, "stdin": subprocess.DEVNULL}
    scheduler = subprocess.Popen(
        [BIN / "dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
        + ["--scheduler-file", str(scheduler_file)],
        stdout=logs["scheduler"],
        stderr=subprocess.STDOUT,
        **common,
    )
    processes = [scheduler]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        workers = subprocess.Popen(
            [BIN / "dask", "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"]
            + ["--host", "127.0.0.1"],
            stdout=logs["workers"],
            stderr=subprocess.STDOUT,
            **common,
        )
        processes.append(workers)
        killer = subprocess.Popen(
            [sys.executable, "-c", KILLER, address], cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        processes.append(killer)
        assert killer.stdout.readline().strip() == "ready"
        command = _cli("sweep", str(small_spec), "--scheduler", address, "--out", str(out), "--fmu-dir", str(FMU_DIR))
        sweep = subprocess.Popen(
            command, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        processes.append(sweep)
        for line in sweep.stderr:
            if line.startswith("sweep small ["):  # the progress bar: the first case is in
                break
        killer.stdin.write("kill\n")
        killer.stdin.flush()
        killed = json.loads(killer.stdout.readline())
        stdout, stderr = sweep.communicate(timeout=300)
        assert sweep.returncode == 0, stderr
        killer.stdin.write("stats\n")
        killer.stdin.flush()
        after = json.loads(killer.stdout.readline())
    finally:
        for process in reversed(processes):
            _stop(process)
        for log in logs.values():
            log.close()
    assert killed["lost"]  # the worker died with a case in progress ...
    assert killed["pid"] not in after["pids"]  # ... its nanny started a new process ...
    assert "killed by signal 9" in (tmp_path / "workers.log").read_text()
    lost = [int(key.rsplit("-", 1)[1]) for key in killed["lost"]]
    run = json.loads((out / "run.json").read_text())
    workers_of = {c["case"]: c["worker"] for c in run["cases"]}
    assert all(workers_of[c] != killed["victim"] for c in lost)  # ... and the others ran its cases again
    result = json.loads(stdout)
    assert result["cases"] == 12 and result["status"] == {"ok": 4, "error": 4, "diverged": 4}
    # each worker process loaded the FMUs once (both schemes share them) and ran its cases on them
    assert all(s["fmu_loads"] == 1 for s in after["stats"].values() if s["cases"]), after
    assert max(s["cases"] for s in after["stats"].values()) > 1
    assert (out / "cases.csv").read_bytes() == (reference / "cases.csv").read_bytes()
    assert (out / "cases.json").read_bytes() == (reference / "cases.json").read_bytes()


def test_bench_sweep_prints_speed_up_and_projection():
    r = {
        "scenario": "paper-bounded",
        "cases": 8,
        "simulated_s": 10.0,
        "runs": {
            1: {"wall_s": 16.0, "cases_per_s": 0.5, "cost_per_case_s": 2.0, "fmu_load_s": 0.6},
            2: {"wall_s": 8.4, "cases_per_s": 0.95, "cost_per_case_s": 2.1, "fmu_load_s": 0.7},
        },
        "speedup": 1.9,
        "efficiency": 0.95,
        "cost_per_case_s": 2.05,
        "projected_workers": 64,
        "projected_cases_per_hour": 64 * 3600 / 2.05 * 0.95,
        "ideal_cases_per_hour": 64 * 3600 / 2.05,
    }
    text = "\n".join(bench_lines(r))
    assert "1 worker : " in text and "speed-up 1.90 x" in text
    assert "64 workers" in text and "106,771 cases per hour" in text
