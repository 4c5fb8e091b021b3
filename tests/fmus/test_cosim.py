"""The co-simulation through the master on the exported FMUs, against the paper's numbers (Secs. IV, V)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from co_sim.simulation.master import Master
from co_sim.simulation.metrics import apparent_stiffness, phase_change_while_stopped, rms, tracking_error
from co_sim.simulation.scenarios import PAPER_SCENARIOS, load_scenario, run_scheme
from co_sim.simulation.system import Component, Connection, System, load_system, parse_assignment
from tests.fmu_fixtures import FMU_DIR, ROOT, build_all

PANDA_GOAL = np.array([0.55, -0.065, 0.56])
CART_GOAL = np.array([0.4, 0.2, 0.2])


@pytest.fixture(scope="module", autouse=True)
def built():
    return build_all()


def _run(scenario: str, scheme: str):
    return run_scheme(load_scenario(scenario), scheme, FMU_DIR)


def test_paper_bounded_proposed_tracks_and_conventional_does_not():
    prop, conv = _run("paper-bounded", "proposed"), _run("paper-bounded", "conventional")
    et = tracking_error(prop)
    assert et[-1] < 1e-3
    assert rms(et[prop.time > 6.0]) < 2e-3
    assert tracking_error(conv)[-1] > 15e-3


def test_paper_collision_is_compliant_and_reaches_the_goal():
    r = _run("paper-collision", "proposed")
    assert 100.0 <= apparent_stiffness(r) <= 140.0
    assert np.linalg.norm(r["Arm.p"][-1] - CART_GOAL) < 1e-3
    pushed = np.linalg.norm(r["Controller.e"], axis=1) > 0.16  # |e| well above c_sig = 0.13 m
    assert pushed.sum() > 300  # for more than 0.3 s
    assert r["Controller.tau_a"][pushed].min() > 1000 * 4.0  # tau_a = tau (1 + exp(a_sig (|e| - c_sig)))
    s = r["Controller.s"][pushed]
    assert (s[0] - s[-1]) / s[0] < 1e-3  # the phase practically stopped while pushed


def test_experiment_payload_steady_state_errors():
    prop, conv = _run("experiment-payload", "proposed"), _run("experiment-payload", "conventional")
    assert np.linalg.norm(prop["Arm.p"][-1] - PANDA_GOAL) < 5e-3
    assert np.linalg.norm(conv["Arm.p"][-1] - PANDA_GOAL) > 20e-3


def test_experiment_human_stop_holds_the_phase_then_reaches_the_goal():
    r = _run("experiment-human-stop", "proposed")
    held = phase_change_while_stopped(r, c_sig=0.05, until=8.0)
    assert held["stopped_from_s"] is not None and 3.5 < held["stopped_from_s"] < 8.0
    assert held["relative_change"] < 0.05
    assert np.linalg.norm(r["Arm.p"][-1] - PANDA_GOAL) < 2e-3


def test_experiment_contact_apparent_stiffness_near_kp():
    """Compliant at K_p = 200 N/m without joint friction; the Panda's identified friction (the
    shipped scenario) resists the push too, so the arm appears stiffer, but still compliant."""
    scenario = load_scenario("experiment-contact")
    frictionless = run_scheme(scenario, "proposed", FMU_DIR, overrides={"Arm.coulomb_friction": 0.0})
    shipped = _run("experiment-contact", "proposed")
    assert abs(apparent_stiffness(frictionless) - 200.0) <= 0.15 * 200.0
    assert apparent_stiffness(frictionless) < apparent_stiffness(shipped) < 1.5 * 200.0


def test_every_paper_scenario_loads_with_two_schemes_or_more():
    for name in PAPER_SCENARIOS:
        scenario = load_scenario(name)
        assert len(scenario.schemes) >= 2, name


def test_master_equals_a_hand_written_loop_over_the_fmus():
    """The master's ordering (documented in co_sim.simulation.master) against the same steps written out."""
    from co_sim.simulation.fmu_instance import FmuInstance

    scenario = load_scenario("paper-bounded")
    system = scenario.scheme_system("proposed").__class__(
        **{**scenario.scheme_system("proposed").__dict__, "stop_time": 0.5}
    )
    with Master(system, FMU_DIR) as master:
        r = master.run()
    params = {c.name: c.parameters for c in system.components}
    inst = {n: FmuInstance(FMU_DIR / f"{system.component(n).fmu}.fmu", n) for n in ("Arm", "Controller", "Disturbance")}
    for n, i in inst.items():
        i.initialize(params[n])
    p_hand = []
    for k in range(501):
        q, qd, p, v = (inst["Arm"].get(x) for x in ("q", "qd", "p", "v"))
        inst["Disturbance"].set("p", p)
        inst["Disturbance"].set("v", v)
        inst["Controller"].set("q", q)
        inst["Controller"].set("qd", qd)
        f, tau = inst["Disturbance"].get("F"), inst["Controller"].get("tau[1..3]")
        p_hand.append(p)
        if k == 500:
            break
        inst["Arm"].set("tau", tau)
        inst["Arm"].set("F_ext", f)
        for i in inst.values():
            i.time = k * 1e-3  # the master's t_k = k h (no accumulated rounding)
            i.step(1e-3)
    for i in inst.values():
        i.free()
    assert np.array_equal(np.array(p_hand), r["Arm.p"])


@pytest.mark.parametrize("scenario", ["paper-bounded", "experiment-payload"])
def test_in_process_run_equals_the_co_simulation(scenario):
    """The cores stepped without FMI (the reference of `bench cosim`) give the co-simulation's numbers."""
    import dataclasses

    from co_sim.simulation.inprocess import simulate_in_process

    system = dataclasses.replace(load_scenario(scenario).scheme_system("proposed"), stop_time=0.3)
    with Master(system, FMU_DIR) as master:
        cosim = master.run()
    inproc = simulate_in_process(system)
    assert inproc.names == cosim.names
    assert np.allclose(inproc.data, cosim.data, rtol=0.0, atol=1e-9)
    assert np.ptp(cosim["Arm.p"], axis=0).max() > 1e-4  # it moved


def test_cli_run_writes_csv_metrics_and_figures(tmp_path):
    from co_sim.cli import main

    out = tmp_path / "bounded"
    code = main(
        [
            "run",
            "paper-bounded",
            "--out",
            str(out),
            "--set",
            "Controller.K_d=[150, 150, 150]",
            "--set",
            "Arm.q0=[0,-0.2,-0.2]",
        ]
    )
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["schemes"]) == {"proposed", "conventional"}
    with open(out / "proposed.csv") as f:
        header = next(csv.reader(f))
    assert header[0] == "time" and "Arm.p[3]" in header and "Controller.tau_a" in header
    rows = np.loadtxt(out / "proposed.csv", delimiter=",", skiprows=1)
    assert rows.shape[0] == 10001
    for fig in ("tracking-error", "position", "disturbance", "phase", "error-decomposition"):
        assert (out / f"paper-bounded-{fig}.png").stat().st_size > 5000
    # the stiffer K_d = 150 shrinks the conventional error ~ F / K_d (paper-bounded: 19.7 mm at 100)
    assert metrics["schemes"]["conventional"]["final_tracking_error_m"] < 15e-3


@pytest.mark.parametrize(
    "args,message",
    [
        (["run", "no-such-scenario"], "unknown scenario 'no-such-scenario'"),
        (["run", "paper-bounded", "--set", "Controller.c_sig=0"], "c_sig"),
        (["run", "paper-bounded", "--set", "Nobody.k=1"], "no component 'Nobody'"),
        (["run", "paper-bounded", "--set", "oops"], "Component.parameter=value"),
    ],
)
def test_cli_run_bad_input_names_the_problem(tmp_path, capsys, args, message):
    from co_sim.cli import main

    assert main(args + ["--out", str(tmp_path / "x")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x" / "metrics.json").exists()


def test_system_description_in_python_and_toml(tmp_path):
    toml = tmp_path / "system.toml"
    toml.write_text(
        'stop_time = 0.2\nconnections = [["Dist.F[1..3]", "Arm.F_ext[1..3]"]]\n'
        '[components.Arm]\nfmu = "Arm_cartesian3"\n[components.Dist]\nfmu = "Disturbance"\n'
        "parameters = { sine_F0 = [0.0, 0.0, 9.81] }\n"
    )
    system = load_system(toml)
    built_in_python = System(
        (Component("Arm", "Arm_cartesian3"), Component("Dist", "Disturbance", {"sine_F0": [0.0, 0.0, 9.81]})),
        (Connection("Dist.F[1..3]", "Arm.F_ext[1..3]"),),
        stop_time=0.2,
    )
    assert system == built_in_python
    with Master(system, FMU_DIR) as master:
        r = master.run()
    assert np.abs(r["Arm.p"][-1] - r["Arm.p"][0]).max() < 1e-9  # 9.81 N up holds the 1 kg mass
    assert parse_assignment("Controller.law=jacobian_transpose") == ("Controller.law", "jacobian_transpose")
    assert parse_assignment("Controller.K_d=[1, 2, 3]") == ("Controller.K_d", [1, 2, 3])
    with pytest.raises(ValueError, match="no component 'Nope'"):
        System((Component("Arm", "Arm_cartesian3"),), (Connection("Nope.F[1..3]", "Arm.F_ext[1..3]"),))


@pytest.mark.parametrize(
    "connection,message",
    [
        (("Arm.q[1..3]", "Dist.v[1..2]"), "sizes differ"),
        (("Arm.tau[1..3]", "Dist.p[1..3]"), "is not an output"),
        (("Dist.F[1..3]", "Arm.p[1..3]"), "is not an input"),
        (("Dist.F[1..3]", "Arm.F_ext[1..4]"), "has no variable 'F_ext\\[1..4\\]'"),
    ],
)
def test_a_miswired_system_is_refused_and_leaves_nothing_behind(monkeypatch, connection, message):
    """A wiring error names the connection; every FMU instantiated so far is freed and unpacked copy removed."""
    import co_sim.simulation.master as master_module

    created = []

    class Recorded(master_module.FmuInstance):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.freed = False
            created.append(self)

        def free(self):
            self.freed = True
            super().free()

    monkeypatch.setattr(master_module, "FmuInstance", Recorded)
    system = System(
        (Component("Arm", "Arm_cartesian3"), Component("Dist", "Disturbance")),
        (Connection(*connection),),
    )
    with pytest.raises(ValueError, match=message):
        Master(system, FMU_DIR)
    assert len(created) == 2 and all(inst.freed for inst in created)
    assert not any(Path(inst.extracted.unzipdir).exists() for inst in created)


def test_fmpy_simulate_of_one_fmu_with_an_input_csv(tmp_path):
    """docs/hosts.md's command line: fmpy simulate CoupledDmp.fmu with the robot position from a CSV."""
    out = tmp_path / "out.csv"
    cmd = [
        str(Path(sys.executable).parent / "fmpy"), "simulate", str(FMU_DIR / "CoupledDmp.fmu"),
        "--input-file", str(ROOT / "co_sim" / "examples" / "robot-position.csv"),
        "--output-interval", "0.001", "--stop-time", "10", "--output-file", str(out),
        "--output-variables", "y_d[3]", "y[3]", "s",
    ]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert rows.shape[0] == 10001
    assert abs(rows["y_d3"][-1] - 0.2) < 1e-3  # the desired DMP reached g_z


def test_cli_run_records_its_overrides_and_keeps_the_default_results(tmp_path, monkeypatch):
    """A run with --set and no --out writes to its own folder and records the overrides it ran."""
    from co_sim.cli import main
    from co_sim.simulation.scenario_run import default_out_dir

    monkeypatch.chdir(tmp_path)
    args = ["run", "experiment-payload", "--no-plots", "--fmu-dir", str(FMU_DIR), "--set", "Arm.payload_mass=1.0"]
    assert main(args) == 0
    out = tmp_path / default_out_dir("experiment-payload", {"Arm.payload_mass": 1.0})
    assert out.name.startswith("experiment-payload-set-") and not (tmp_path / "results" / "experiment-payload").exists()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["overrides"] == {"Arm.payload_mass": 1.0}
    assert metrics["scheme_overrides"]["conventional"] == {"Controller.coupling": False, "Arm.payload_mass": 1.0}
    # the heavier payload is what ran: the conventional offset is well beyond the shipped 0.5 kg's m g / K_p
    final = metrics["schemes"]["conventional"]["final_distance_to_goal_m"]
    assert final > 1.5 * 0.5 * 9.81 / 200.0
    assert default_out_dir("experiment-payload", None) == Path("results") / "experiment-payload"
    assert default_out_dir("experiment-payload", {"Arm.payload_mass": 2.0}) != out.relative_to(tmp_path)


@pytest.mark.parametrize(
    "text,message",
    [
        ('extends = "paper-bounded.toml"\nstop_tme = 2.0\n', "unknown key 'stop_tme'; allowed: "),
        (
            'extends = "paper-bounded.toml"\n[components.Arm]\nfmu = "Arm_cartesian3"\nparameter = { q0 = [0, 0] }\n',
            "components.Arm: unknown key 'parameter'; allowed: fmu, parameters",
        ),
        ('extends = "no-such-base"\n', "extends = 'no-such-base' is neither a file beside it nor a shipped scenario"),
        ("extends = 3\n", "extends must be a file name (a string), got 3"),
    ],
)
def test_cli_run_refuses_a_scenario_file_with_a_bad_key(tmp_path, capsys, text, message):
    """A typo in a scenario file is an error naming the file and the key, never a silent default."""
    from co_sim.cli import main

    path = tmp_path / "mine.toml"
    path.write_text(text)
    assert main(["run", str(path), "--out", str(tmp_path / "x"), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and message in err
    assert not (tmp_path / "x").exists()


def test_a_scenario_anywhere_extends_a_shipped_base_by_name(tmp_path):
    """extends = "system-cartesian3" (or "paper-bounded.toml") from a folder of one's own."""
    path = tmp_path / "mine.toml"
    path.write_text(
        'extends = "paper-bounded"\nstop_time = 2.0\n[schemes.stiff]\n"Controller.K_d" = [400.0, 400.0, 400.0]\n'
    )
    scenario = load_scenario(str(path))
    assert scenario.system.stop_time == 2.0 and scenario.system.step_size == 1e-3
    assert set(scenario.schemes) == {"proposed", "conventional", "stiff"}
    assert scenario.system.component("Disturbance").parameters["sine_omega"] == 0.785
    (tmp_path / "system-cartesian3.toml").write_text('stop_time = 3.0\n[components.Arm]\nfmu = "Arm_cartesian3"\n')
    local = tmp_path / "local.toml"
    local.write_text('extends = "system-cartesian3.toml"\n')
    assert load_scenario(str(local)).system.stop_time == 3.0  # a file beside it comes first
