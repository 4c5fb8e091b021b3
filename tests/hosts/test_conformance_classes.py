"""``dmp-cosim check-fmu``: every finding is a violation, a robustness defect or a liberty; the verdict
fails only on violations (``--strict``: on robustness findings too); cases that could not run are
reported, not passed.

The replays of hand-made records check single rules; small C FMUs broken on purpose (the C source of
tests/hosts/test_conformance.py) each fail in their class: a violation FMU, a robustness-only FMU (passes,
fails with ``--strict``), a liberty-only FMU (passes), and one that answers fmi2Fatal.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from co_sim import conformance
from co_sim.conformance import (
    CheckOptions,
    DescribedVariable,
    Program,
    Segment,
    check_fmu,
    judge_segment,
    settable_states,
)
from tests.hosts.test_conformance import build_fmu, failing

QUICK = CheckOptions(fuzz=12, timeout=20.0, cycles=8)
DMP_COSIM = str(Path(sys.executable).with_name("dmp-cosim"))


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("conformance_classes")
    bugs = {
        "good": (),
        "violation": ("BUG_STEP_FAILED", "BUG_DISCARD_GET"),
        "robustness": ("BUG_TRUST_STATE", "BUG_SEGV_VR"),
        "liberty": ("BUG_LENIENT",),
        "fatal": ("BUG_FATAL",),
    }
    return {name: build_fmu(folder, name, defines) for name, defines in bugs.items()}


@pytest.fixture(scope="module")
def facts(built, tmp_path_factory) -> conformance.Facts:
    return conformance.unpack(built["good"], tmp_path_factory.mktemp("facts"))


def replay(facts, program: Program, statuses: list, values: dict[int, list] | None = None) -> conformance.CaseResult:
    """Judge ``program`` as if the FMU had answered ``statuses`` (and read ``values`` at op index)."""
    records = []
    for i, (op, status) in enumerate(zip(program.ops, statuses, strict=True)):
        rec = {"seg": 0, "i": i, "op": op["op"], "status": status}
        if op["op"] == "instantiate":
            rec = {"seg": 0, "i": i, "op": "instantiate", "ptr": status}
        if values and i in values:
            rec["values"] = values[i]
        records.append(rec)
    return judge_segment(facts, Segment("calls", "replayed by hand", program.ops), records, True)


def started(facts) -> tuple[Program, list]:
    """A program that started an instance, and the statuses of a correct FMU for it."""
    return Program(facts).start(), [True, 0, 0, 0]


def classes(result: conformance.CaseResult) -> list[tuple[str, str]]:
    return [(f["kind"], f["class"]) for f in result.findings]


# -- single rules ---------------------------------------------------------------------------------------------
def test_initial_exact_and_approx_variables_are_settable_before_initialization():
    """FMI 2.0 sec. 4.2.4, conditions 1 and 3: initial exact or approx in instantiated, exact also in
    initialization mode, whatever the causality (an output too)."""
    exact = DescribedVariable("x", 1, "Real", "output", "continuous", "exact", 1.0)
    approx = DescribedVariable("x", 1, "Real", "output", "continuous", "approx", 1.0)
    calculated = DescribedVariable("y", 2, "Real", "output", "continuous", "calculated", 0.0)
    assert settable_states(exact) == {"instantiated", "initializationMode"}
    assert settable_states(approx) == {"instantiated"}
    assert settable_states(calculated) == set()


def test_a_fixed_parameter_set_in_step_mode_is_a_liberty_citing_fmi3(facts):
    k = next(v for v in facts.variables if v.name == "k")
    program, statuses = started(facts)
    program.call("setReal", vrs=[k.vr], values=[k.start])
    result = replay(facts, program, [*statuses, 0])
    assert classes(result) == [("illegal OK", "liberty")]
    assert "FMI 3.0" in result.findings[0]["rule"] and result.outcome == "liberty"


def test_a_status_read_after_fmi2error_is_a_liberty_but_a_step_there_a_violation(facts):
    program = Program(facts).instantiate().call("setupExperiment", start=math.nan).call("getRealStatus", kind=2)
    assert classes(replay(facts, program, [True, 3, 0])) == [("illegal OK", "liberty")]
    program = Program(facts).instantiate().call("setupExperiment", start=math.nan).call("doStep", h=facts.step)
    result = replay(facts, program, [True, 3, 0])
    assert classes(result) == [("illegal OK", "violation")] and "sec. 4.2.4" in result.findings[0]["rule"]


def test_fmi2discard_from_fmi2getreal_is_a_violation_of_sec_2_1_3(facts):
    program, statuses = started(facts)
    program.read()
    result = replay(facts, program, [*statuses, 2])
    assert classes(result) == [("bad status", "violation")]
    assert "sec. 2.1.3" in result.findings[0]["rule"] and "fmi2GetReal" in result.findings[0]["detail"]
    program, statuses = started(facts)
    program.call("doStep", h=facts.step).call("getRealStatus", kind=2)  # both may answer fmi2Discard
    assert replay(facts, program, [*statuses, 2, 2]).findings == []


def test_after_a_discarded_step_the_instance_is_in_step_failed(facts):
    """fmi2DoStep there answered fmi2OK is an illegal OK; reading, fmi2Terminate and fmi2Reset are legal."""
    program, statuses = started(facts)
    program.call("doStep", h=facts.step).read().call("doStep", h=facts.step)
    result = replay(facts, program, [*statuses, 2, 0, 0], {5: [1.0]})
    assert classes(result) == [("illegal OK", "violation")] and "stepFailed" in result.findings[0]["detail"]
    program, statuses = started(facts)
    program.call("doStep", h=facts.step).read().call("getBooleanStatus", kind=3).call("terminate").call("reset")
    assert replay(facts, program, [*statuses, 2, 0, 0, 0, 0], {5: [1.0]}).findings == []


def test_a_nan_passed_through_or_following_a_bad_value_is_not_a_silent_nan(facts):
    u, g = (next(v for v in facts.variables if v.name == name) for name in ("u", "g"))
    program, statuses = started(facts)
    program.call("setReal", vrs=[u.vr], values=[math.nan]).call("doStep", h=facts.step).read()
    assert replay(facts, program, [*statuses, 0, 0, 0], {6: [math.nan]}).findings == []
    program = Program(facts).start(parameters={g.vr: math.inf}).read()
    result = replay(facts, program, [True, 0, 0, 0, 0, 0], {5: [math.inf]})
    assert classes(result) == [("bad value accepted", "robustness")]  # counted once, not again as a NaN
    program, statuses = started(facts)
    program.call("doStep", h=facts.step).read()  # nothing non-finite was written
    assert classes(replay(facts, program, [*statuses, 0, 0], {5: [math.nan]})) == [("silent NaN", "violation")]


def test_values_outside_min_max_accepted_are_a_liberty_non_finite_ones_robustness(facts):
    k = next(v for v in facts.variables if v.name == "k")
    for value, cls in ((k.max + 1.0, "liberty"), (math.nan, "robustness")):
        program = Program(facts).start(parameters={k.vr: value})
        assert classes(replay(facts, program, [True, 0, 0, 0, 0])) == [("bad value accepted", cls)]


def test_null_arguments_answered_ok_are_robustness(facts):
    program, statuses = started(facts)
    program.call("getReal", vrs=[facts.outputs[0].vr], null_values=True)
    program.call("doStep", h=facts.step, null_c=True, legal=[])
    result = replay(facts, program, [*statuses, 0, 0])
    assert classes(result) == [("illegal OK", "robustness")] * 2 and result.outcome == "robustness"
    assert "NULL values" in result.bad_call


# -- the broken FMUs, each in its class -----------------------------------------------------------------------
def test_the_correct_fmu_discards_the_long_step_and_recovers(built):
    """The C FMU discards steps over 1 s: the stepFailed cases ran that path, and passed."""
    report = check_fmu(built["good"], QUICK, progress=False)
    assert report.passed and report.count_class("violation") == report.count_class("robustness") == 0
    cases = [c for c in report.cases if c.description.startswith("a step of")]
    assert len(cases) == 2 and all(c.outcome == "ok" for c in cases)
    assert all(any("a step longer than 1 s" in str(line) for line in c.log) for c in cases)  # discarded
    assert "fmi2Reset" in cases[-1].description


def test_a_violation_fmu_fails_with_the_rules_it_breaks(built):
    """A step after a discarded one answered fmi2OK, and fmi2Discard from fmi2GetReal."""
    report = check_fmu(built["violation"], QUICK, progress=False)
    assert not report.passed
    details = [(f["detail"], f["rule"]) for c in report.cases for f in c.findings if f["class"] == "violation"]
    assert any("after a doStep answered fmi2Discard (stepFailed)" in d and "4.2.4" in r for d, r in details)
    assert any("fmi2GetReal" in d and "fmi2Discard" in d and "2.1.3" in r for d, r in details)
    stepped = failing(report, "illegal OK", "violation")
    assert any(d.startswith("a step of") for d in stepped)


def test_a_robustness_only_fmu_passes_and_fails_with_strict(built, tmp_path):
    """It crashes on unknown value references and on a garbage state of exactly the right size."""
    report = check_fmu(built["robustness"], QUICK, progress=False)
    assert report.count_class("violation") == 0 and report.passed
    crashed = failing(report, "crash", "robustness")
    assert any("of random bytes, of the size of a real one" in d for d in crashed)
    assert "fmi2GetReal of value reference 0xFFFFFFFF" in crashed
    assert not check_fmu(built["robustness"], CheckOptions(fuzz=0, cycles=4, strict=True), progress=False).passed
    out = tmp_path / "check.json"
    plain = subprocess.run([DMP_COSIM, "check-fmu", str(built["robustness"])], capture_output=True, text=True)
    strict = subprocess.run(
        [DMP_COSIM, "check-fmu", str(built["robustness"]), "--strict", "--json", str(out)],
        capture_output=True,
        text=True,
    )
    assert plain.returncode == 0 and plain.stdout.splitlines()[2].split()[-1] == "PASS"
    assert strict.returncode == 1 and strict.stdout.splitlines()[2].split()[-1] == "FAIL"
    (entry,) = json.loads(out.read_text())["fmus"]
    counted = sum(any(f["class"] == "robustness" for f in c["findings"]) for c in entry["cases"])
    assert entry["summary"]["robustness"] == counted > 0 and entry["summary"]["strict"] is True


def test_a_liberty_only_fmu_passes_even_strict(built, tmp_path):
    """It accepts a fixed parameter in step mode, statuses before initialization, k out of min/max and
    a missing resource location: all allowed by FMI 2.0."""
    out = tmp_path / "check.json"
    done = subprocess.run(
        [DMP_COSIM, "check-fmu", str(built["liberty"]), "--fuzz", "8", "--strict", "--json", str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout[-3000:]
    header, _, row = done.stdout.splitlines()[:3]
    table = dict(zip(header.replace("abn. exits", "abn.exits").split()[:6], row.split()[:6]))
    (entry,) = json.loads(out.read_text())["fmus"]
    summary = entry["summary"]
    assert summary["violation"] == summary["robustness"] == 0 and summary["liberty"] > 0
    assert table["liberties"] == str(summary["liberty"]) and table["violations"] == "0"
    liberties = {c["description"] for c in entry["cases"] if c["outcome"] == "liberty"}
    assert {
        "fmi2SetReal on a fixed parameter (k) in stepComplete (illegal)",
        "fmi2GetRealStatus in instantiated (illegal)",
        "fmi2Instantiate with a non-existent resource location: NULL expected (liberty)",
        "parameter k = above max 100.0 before initialization",
    } <= liberties
    for case in entry["cases"]:
        assert all(f["class"] in conformance.CLASSES and f["kind"] in conformance.KINDS for f in case["findings"])


def test_cases_after_fmi2fatal_are_not_run_replayed_and_the_exit_crash_is_seen(built):
    """The FMU answers fmi2Fatal to a step with a non-finite input and to fmi2ExitInitializationMode with
    g non-finite, and aborts at exit once an instance was freed after that. The fatal cases are not run
    (one that shared its process is replayed in a fresh one); the cases after them run in a fresh
    process; every process's exit is judged."""
    report = check_fmu(built["fatal"], CheckOptions(fuzz=0, cycles=4), progress=False)
    by_name = {c.description: c for c in report.cases}
    fatal = by_name["parameter g = NaN before initialization"]
    assert "fmi2Fatal from fmi2ExitInitializationMode" in fatal.not_run and fatal.replayed
    assert ("abnormal exit", "robustness") in classes(fatal)  # an abort after fatal -> free -> exit
    first = by_name["input u = nan, then finite again"]
    assert "fmi2Fatal from fmi2DoStep" in first.not_run and first.outcome == "robustness"
    after = by_name["input u = 1e+308, then finite again"]  # ran in the process after the fatal ones
    assert after.outcome == "ok" and not after.not_run
    assert not any("skipped" in call for call in after.calls)
    assert report.count_class("not run") >= 5 and report.count_class("violation") == 0
    assert "not run" in conformance.format_table([report]).splitlines()[0]
    assert any(line.startswith("conf: robustness:") for line in conformance.format_failures([report]).splitlines())
