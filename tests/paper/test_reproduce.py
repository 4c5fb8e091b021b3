"""`dmp-cosim reproduce` on the built FMUs: the claims table is accepted, and each ablation fails
the rows about the mechanism it removes.

One reproduce per table (normal and three ablations, ~30 s each), shared by the tests of a module.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from co_sim.cli import main
from co_sim.paper import claims, error_dynamics
from co_sim.paper.reproduce import (
    ABLATIONS,
    GAIN_RTOL,
    STIFF_SCALE,
    ConventionalRuns,
    ablation_overrides,
    default_out,
    reproduce,
)
from co_sim.simulation.metrics import tracking_error
from co_sim.simulation.results import Results
from co_sim.simulation.scenarios import PAPER_SCENARIOS, load_scenario
from tests.fmu_fixtures import FMU_DIR, build_all

pytestmark = pytest.mark.slow  # the paper's table, with each ablation

#: the rows each ablation must fail, by (scenario, start of the claim): written out here so that a
#: change of a row's mechanism column shows up as a test failure, not as a silently weaker test
MUST_FAIL = {
    "coupling": {
        ("paper-bounded", "proposed: final tracking error"),
        ("paper-bounded", "proposed: RMS tracking error"),
        ("paper-bounded", "K_d the conventional scheme needs to match the proposed's RMS"),
        ("paper-bounded", "K_d the conventional scheme needs to match the proposed's max"),
        ("paper-bounded", "K_d the conventional scheme needs to match the proposed's final"),
        ("experiment-payload", "proposed: steady-state error"),
        ("experiment-human-stop", "proposed: final distance to the goal"),
    },
    "phase_stop": {
        ("paper-collision", "proposed: apparent stiffness"),
        ("paper-collision", "proposed: delay of the phase"),
        ("experiment-human-stop", "proposed: change of s"),
        ("experiment-human-stop", "proposed: peak end-effector speed after the hand lets go"),
        ("experiment-contact", "proposed: delay of the phase"),
    },
    "compliance": {
        ("paper-bounded", "conventional: final tracking error"),
        ("paper-collision", "proposed: apparent stiffness"),
        ("experiment-payload", "conventional: steady-state error"),
        ("experiment-contact", "proposed: apparent stiffness"),
    },
}


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    """`dmp-cosim reproduce [--ablate A]` per ablation (None: the normal table), run on first use.

    Returns {"code": exit code, "out": folder, **summary.json}.
    """
    build_all()
    done: dict[str | None, dict] = {}

    def get(ablation: str | None) -> dict:
        if ablation not in done:
            out = tmp_path_factory.mktemp(f"paper-{ablation}")
            argv = ["reproduce", "--out", str(out), "--fmu-dir", str(FMU_DIR)]
            code = main(argv + (["--ablate", ablation] if ablation else []))
            done[ablation] = {"code": code, "out": out, **json.loads((out / "summary.json").read_text())}
        return done[ablation]

    return get


def _key(row: dict) -> tuple[str, str] | None:
    for scenario, start in set().union(*MUST_FAIL.values()):
        if row["scenario"] == scenario and row["claim"].startswith(start):
            return scenario, start
    return None


def test_the_cli_table_has_no_fail_and_exits_0(tables):
    doc = tables(None)
    rows = doc["claims"]
    assert doc["code"] == 0 and doc["accepted"] is True and doc["ablation"] is None
    assert [r["result"] for r in rows if r["result"] not in ("pass", "differs")] == []
    assert all(r["why"] for r in rows if r["result"] == "differs")
    assert {r["mechanism"] for r in rows} <= {", ".join(m) for m in _mechanism_sets()}
    text = (doc["out"] / "summary.md").read_text()
    for name in PAPER_SCENARIOS:  # each scenario's own step, not a hard-coded one
        assert f"{name} {1e3 * load_scenario(name).system.step_size:g} ms" in text
    assert "experiment-payload 2 ms" in text and "paper-bounded 1 ms" in text
    # the gain rows differ from the paper's 25000 and say why
    gains = [r for r in rows if r["claim"].startswith("K_d the conventional")]
    assert len(gains) == 3 and all(r["result"] == "differs" for r in gains)


def _mechanism_sets():
    return {c.mechanism for c in claims.CLAIMS}


def test_the_must_fail_lists_are_the_mechanism_column():
    """MUST_FAIL[ablation] is exactly the rows whose mechanism column names the removed mechanism."""
    every = set().union(*MUST_FAIL.values())
    for ablation, mechanism in ABLATIONS.items():
        about = [c for c in claims.CLAIMS if mechanism in c.mechanism]
        keys = {
            (scenario, start)
            for c in about
            for scenario, start in every
            if c.scenario == scenario and c.claim.format(payload=0.5).startswith(start)
        }
        assert keys == MUST_FAIL[ablation] and len(about) == len(keys), ablation
    for c in claims.CLAIMS:
        assert set(c.mechanism) <= set(claims.MECHANISMS), c.claim


@pytest.mark.parametrize("ablation", ["coupling", "phase_stop", "compliance"])
def test_an_ablation_fails_every_row_about_its_mechanism(tables, ablation):
    result = tables(ablation)
    rows = result["claims"]
    failed = {_key(r) for r in rows if r["result"] == "FAIL"}
    missing = MUST_FAIL[ablation] - failed
    assert not missing, f"with {ablation} removed these rows still pass: {sorted(missing)}"
    assert result["code"] == 1 and result["accepted"] is False and result["ablation"] == ablation
    assert f"Ablation: {ABLATIONS[ablation]} removed" in (result["out"] / "summary.md").read_text()
    for r in rows:  # no ablation touches the baseline
        if r["mechanism"] == "baseline":
            assert r["result"] == "pass", r


def test_the_gain_search_brackets_the_proposed_metric(tables):
    """A fresh conventional run at the found K_d matches the proposed's metric within the search tolerance."""
    searches = tables(None)["gain_searches"]
    assert set(searches) == set(claims.GAIN_METRICS)
    runs = ConventionalRuns(FMU_DIR, {})
    proposed = Results.from_csv(tables(None)["out"] / "paper-bounded" / "proposed.csv")
    for name, match in searches.items():
        lo, hi = match["bracket"]
        assert lo <= match["gain"] <= hi and lo < hi, match
        target = claims.gain_metric(name, proposed)
        assert target == pytest.approx(match["target"], rel=1e-6)  # the CSV keeps 10 digits
        assert claims.gain_metric(name, runs(lo)) > target > claims.gain_metric(name, runs(hi))
        fresh = claims.gain_metric(name, runs(match["gain"]))
        assert abs(fresh / target - 1.0) <= GAIN_RTOL, (name, fresh, target)
        assert claims.PAPER_STIFF_KD / match["gain"] > 4.0  # far below the paper's 25000


def test_the_linear_error_dynamics_match_the_simulation(tables):
    """(10) and (17) on the run's own F(t) give the simulated |e_t| of both schemes after the transient."""
    bounded = load_scenario("paper-bounded").system.component("Controller").parameters
    for scheme, coupling in (("proposed", True), ("conventional", False)):
        r = _bounded_run(tables, scheme)
        t = r.time
        predicted = error_dynamics.tracking_error(
            t,
            r["Disturbance.F"],
            error_dynamics.TargetImpedance.of_controller(bounded),
            error_dynamics.VirtualDmpError.of_controller(bounded),
            coupling=coupling,
        )
        late = t > claims.TRANSIENT_END
        simulated = tracking_error(r)
        assert np.abs(predicted[late] - simulated[late]).max() < 0.01 * simulated[late].max(), scheme


def _bounded_run(tables, scheme) -> Results:
    return Results.from_csv(tables(None)["out"] / "paper-bounded" / f"{scheme}.csv")


def test_ablation_overrides_remove_one_mechanism():
    assert ablation_overrides("paper-bounded", None) == {}
    assert ablation_overrides("experiment-payload", "coupling") == {"Controller.coupling": False}
    assert ablation_overrides("paper-collision", "phase_stop") == {"Controller.phase_stop": False}
    panda = load_scenario("experiment-contact").system.component("Controller").parameters
    stiff = ablation_overrides("experiment-contact", "compliance")
    assert stiff["Controller.K_p"] == [STIFF_SCALE * k for k in panda["K_p"]]
    assert np.allclose(stiff["Controller.D_p"], [math.sqrt(STIFF_SCALE) * d for d in panda["D_p"]])
    assert ablation_overrides("paper-stiff-conventional", "compliance") == {}  # already stiff
    with pytest.raises(ValueError, match="unknown ablation 'gravity'"):
        ablation_overrides("paper-bounded", "gravity")
    with pytest.raises(ValueError, match="unknown ablation 'gravity'"):
        reproduce(ablation="gravity")
    assert default_out(None) == Path("results/paper")
    assert default_out("coupling") == Path("results/paper-ablate-coupling")


def test_the_search_keeps_the_damping_rule_of_paper_stiff_conventional():
    """D_d = D_d0 sqrt(K_d / K_d0) at K_d = 25000 gives paper-stiff-conventional's D_d."""
    runs = ConventionalRuns(FMU_DIR, {})
    stiff = load_scenario("paper-stiff-conventional").system.component("Controller").parameters
    scale = stiff["K_d"][0] / runs.K0[0]
    assert np.allclose([math.sqrt(scale) * d for d in runs.D0], stiff["D_d"])


PAPER_TEXT = Path(__file__).resolve().parents[3] / "shared" / "paper" / "vlachos-doulgeri-coupled-dmp.md"


def test_every_claim_says_where_its_paper_value_comes_from():
    """Each row's source is the text (its quotation found in the paper), a figure (numbered), or
    inferred; a number the text does not give is never cited as if it did (issue 24)."""
    for c in claims.CLAIMS:
        assert re.match(r"^(text \(Sec\. (IV|V): '.+'\)|figure \d+ |inferred)", c.source), c.source
        paper_numbers = re.findall(r"\d+(?:\.\d+)?", re.sub(r"\{[^}]*\}|Fig\. \d+", "", c.paper))
        if c.source.startswith("figure"):  # read off a plot: the quotation, if any, gives no such number
            quoted = " ".join(re.findall(r"'([^']*)'", c.source))
            assert not any(n in quoted for n in paper_numbers), c.source
    if PAPER_TEXT.is_file():  # the paper beside the checkout: every quotation is the paper's
        text = re.sub(r"\s+", " ", PAPER_TEXT.read_text()).replace("$", "")
        for c in claims.CLAIMS:
            for quoted in re.findall(r"'([^']*)'", c.source):
                assert quoted.replace(" ", "") in text.replace(" ", ""), quoted


def test_summary_markdown_takes_a_findings_section():
    row = {
        "scenario": "s",
        "claim": "a | b",
        "mechanism": "coupling",
        "paper": "p",
        "source": "text (Sec. IV: 'q')",
        "ours": 1.0,
        "unit": "mm",
        "tolerance": "< 2 mm",
        "result": "FAIL",
        "why": "",
    }
    text = claims.summary_markdown([row], {"s": 0.002}, findings=["First paragraph.", "Second."])
    assert "steps: s 2 ms" in text and "a \\| b" in text and "**FAIL**" in text
    assert text.index("## Findings") < text.index("First paragraph.") < text.index("Second.")
    assert not claims.accepted([row]) and claims.accepted([{**row, "result": "differs", "why": "because"}])
    assert not claims.accepted([{**row, "result": "differs", "why": ""}])


def test_cli_rejects_an_unknown_ablation(capsys):
    with pytest.raises(SystemExit) as err:
        main(["reproduce", "--ablate", "gravity"])
    assert err.value.code == 2
    assert "invalid choice: 'gravity'" in capsys.readouterr().err


def test_the_linear_error_dynamics_name_a_bad_force_array():
    t = np.arange(5) * 1e-3
    with pytest.raises(ValueError, match=r"F must be one row per time sample: F shape \(4, 3\), 5 times"):
        ones = np.ones(3)
        impedance, dmp = error_dynamics.TargetImpedance(ones, ones, ones), error_dynamics.VirtualDmpError(1.0, 1.0, 1.0)
        error_dynamics.tracking_error(t, np.zeros((4, 3)), impedance, dmp, coupling=True)
