"""`dmp-cosim reproduce`: every scenario of the paper, and results/paper/summary.md (paper vs ours).

The claims and their tolerances are in :mod:`co_sim.paper.claims`. Besides the scenarios' runs, the
conventional scheme of paper-bounded is re-run with K_d varied (D_d = D_d0 sqrt(K_d / K_d0), the
rule of paper-stiff-conventional) to find the gain that matches the proposed scheme (Sec. IV).

An ablation removes one mechanism from every scheme of every scenario, so the rows about it must
fail: ``coupling`` ("Controller.coupling" = false), ``phase_stop`` ("Controller.phase_stop" = false:
tau_a = tau for any error, eq. 8) or ``compliance`` (K_d raised :data:`STIFF_SCALE` times
over the system's nominal gain, D_d by its square root: the damping ratio kept).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from co_sim.paper.claims import (
    GAIN_METRICS,
    PAPER_STIFF_KD,
    Evidence,
    accepted,
    evaluate_claims,
    gain_metric,
    scenario_facts,
    summary_markdown,
)
from co_sim.paper.ringing import ringing_finding, ringing_study
from co_sim.simulation.outputs import OutputSet
from co_sim.simulation.results import Results
from co_sim.simulation.scenario_run import run_scenario
from co_sim.simulation.scenarios import PAPER_SCENARIOS, load_scenario, run_scheme, scenario_path, write_json
from co_sim.simulation.system import read_toml
from fmu_sources.cores.controller import TASK_GAINS

#: ablation name -> the mechanism (claims.MECHANISMS) it removes
ABLATIONS = {"coupling": "coupling", "phase_stop": "phase stopping", "compliance": "compliance"}
#: stiffness factor of the compliance ablation: the paper's 250 (paper-stiff-conventional) makes the
#: Panda's 500 Hz loop unstable (the human-stop run fails), 100 keeps it stable and still non-compliant
STIFF_SCALE = 100.0
#: relative tolerance on the matched metric of the K_d search
GAIN_RTOL = 0.01


def _root_controller(name: str) -> dict:
    """The Controller parameters of the system file at the root of the scenario's ``extends`` chain."""
    path = scenario_path(name)
    while (parent := read_toml(path).get("extends")) is not None:
        path = path.parent / parent
    return load_scenario(str(path)).system.component("Controller").parameters


def ablation_overrides(name: str, ablation: str | None) -> dict[str, object]:
    """The overrides that remove ``ablation``'s mechanism from every scheme of scenario ``name``."""
    if ablation is None:
        return {}
    if ablation not in ABLATIONS:
        raise ValueError(f"unknown ablation {ablation!r}; ablations: {', '.join(ABLATIONS)}")
    if ablation == "coupling":
        return {"Controller.coupling": False}
    if ablation == "phase_stop":
        return {"Controller.phase_stop": False}
    nominal = _root_controller(name)
    own = load_scenario(name).system.component("Controller").parameters
    K, D = TASK_GAINS[str(nominal["law"])]  # the gains of the scenario's law
    stiff = [STIFF_SCALE * float(k) for k in nominal[K]]
    if all(float(k) >= s for k, s in zip(own[K], stiff, strict=True)):
        return {}  # already stiff (paper-stiff-conventional)
    return {f"Controller.{K}": stiff, f"Controller.{D}": [math.sqrt(STIFF_SCALE) * float(d) for d in nominal[D]]}


@dataclass(frozen=True)
class GainMatch:
    """The conventional K_d whose ``metric`` equals the proposed's ``target`` (m).

    ``bracket`` = (K_d with the metric above the target, K_d with it below), both run; ``value``
    is the conventional's metric at ``gain``. ``gain`` is NaN when no K_d up to the search's upper
    bound matches.
    """

    metric: str
    target: float
    gain: float
    value: float
    bracket: tuple[float, float]


class ConventionalRuns:
    """The conventional scheme of paper-bounded at K_d = c K_d0, D_d = sqrt(c) D_d0, cached by K_d."""

    def __init__(self, fmu_dir: str | Path, overrides: dict[str, object], seed: Results | None = None) -> None:
        self.scenario = load_scenario("paper-bounded")
        nominal = self.scenario.scheme_system("conventional").component("Controller").parameters
        self.K0 = [float(k) for k in nominal["K_d"]]
        self.D0 = [float(d) for d in nominal["D_d"]]
        self.fmu_dir = fmu_dir
        self.overrides = {k: v for k, v in overrides.items() if k not in ("Controller.K_d", "Controller.D_d")}
        self.cache: dict[float, Results] = {}
        if seed is not None:
            gains = self.scenario.scheme_system("conventional", overrides).component("Controller").parameters["K_d"]
            self.cache[float(gains[0])] = seed

    def __call__(self, gain: float) -> Results:
        if gain not in self.cache:
            scale = gain / self.K0[0]
            overrides = {
                **self.overrides,
                "Controller.K_d": [scale * k for k in self.K0],
                "Controller.D_d": [math.sqrt(scale) * d for d in self.D0],
            }
            self.cache[gain] = run_scheme(self.scenario, "conventional", self.fmu_dir, overrides)
        return self.cache[gain]


def match_gain(
    metric: str, target: float, run_at: Callable[[float], Results], k_start: float, k_max: float
) -> GainMatch:
    """Search log K_d for the conventional metric = ``target`` within :data:`GAIN_RTOL`.

    The metric falls as K_d rises (~ F / K_d), so the first step takes slope -1 in log-log; then
    regula falsi on the bracket. The result is closed by a run on each side of the target.
    """
    tol = math.log1p(GAIN_RTOL)

    def gap(x: float) -> float:
        return math.log(gain_metric(metric, run_at(math.exp(x))) / target)

    x_max = math.log(k_max)
    above: tuple[float, float] | None = None  # (x, gap > 0): metric too large, K_d too low
    below: tuple[float, float] | None = None
    x = math.log(k_start)
    for _ in range(20):
        f = gap(x)
        if f > 0.0:
            above = (x, f) if above is None or x > above[0] else above
        else:
            below = (x, f) if below is None or x < below[0] else below
        best = min((p for p in (above, below) if p is not None), key=lambda p: abs(p[1]))
        if above is not None and below is not None and abs(best[1]) <= tol:
            gain = math.exp(best[0])
            value = gain_metric(metric, run_at(gain))
            return GainMatch(metric, target, gain, value, (math.exp(above[0]), math.exp(below[0])))
        if above is not None and below is not None:
            (xa, fa), (xb, fb) = above, below
            x = xa + fa * (xb - xa) / (fa - fb)
            if min(abs(x - xa), abs(x - xb)) < tol / 4:  # step past the target from the best point
                x = best[0] + best[1] + math.copysign(tol / 2, best[1])
        else:
            x = x + f + (tol / 2 if below is None else -tol / 2)  # slope -1, aimed just past the target
            if x > x_max:
                if above is not None and above[0] >= x_max:
                    return GainMatch(metric, target, math.nan, math.nan, (math.exp(above[0]), math.nan))
                x = x_max
    raise RuntimeError(f"K_d search on {metric} did not converge: above {above}, below {below}")


def match_gains(runs: dict[str, Results], fmu_dir: str | Path, overrides: dict[str, object]) -> dict[str, GainMatch]:
    """For each of GAIN_METRICS, the conventional K_d that matches the proposed run of paper-bounded."""
    run_at = ConventionalRuns(fmu_dir, overrides, seed=runs["conventional"])
    k_start = run_at.K0[0]
    return {
        name: match_gain(name, gain_metric(name, runs["proposed"]), run_at, k_start, 4 * PAPER_STIFF_KD)
        for name in GAIN_METRICS
    }


def default_out(ablation: str | None) -> Path:
    return Path("results/paper") if ablation is None else Path(f"results/paper-ablate-{ablation}")


def reproduce(
    out_dir: str | Path | None = None,
    fmu_dir: str | Path = "build/fmus",
    progress: bool = True,
    ablation: str | None = None,
    findings: Sequence[str] | None = None,
    standalone: bool = False,
    fmi_version: int = 2,
) -> dict:
    """Run every paper scenario into ``out_dir/<scenario>/`` and write ``summary.md`` / ``summary.json``.

    ``ablation`` (one of :data:`ABLATIONS`) removes a mechanism from every scheme; the default
    folder is then results/paper-ablate-<ablation>. ``findings``: paragraphs for a "Findings"
    section after the table (None: why the Panda rang, ``co_sim.paper.ringing``, for the table without
    ablation). ``standalone``: with the standalone (plain C) FMUs in ``fmu_dir``; ``fmi_version``: FMUs of
    FMI 2.0 (2) or FMI 3.0 (3). Written as one set
    (:class:`~co_sim.simulation.outputs.OutputSet`): the folder keeps its previous outputs until every
    new one is written. Returns the folder, the summary's
    path, each scenario's folder and files, the rows, the K_d searches and ``accepted``: every row
    pass or an explained differs.
    """
    if ablation is not None and ablation not in ABLATIONS:
        raise ValueError(f"unknown ablation {ablation!r}; ablations: {', '.join(ABLATIONS)}")
    out = Path(out_dir) if out_dir is not None else default_out(ablation)
    all_runs, steps, folders = {}, {}, {}
    with OutputSet(out) as outputs:  # an unwritable folder is found here; Ctrl-C leaves the old set
        for name in PAPER_SCENARIOS:
            overrides = ablation_overrides(name, ablation)
            result = run_scenario(
                name, outputs.path(name), overrides, fmu_dir=fmu_dir, progress=progress, standalone=standalone,
                fmi_version=fmi_version,
            )  # fmt: skip
            all_runs[name] = result["runs"]
            steps[name] = load_scenario(name).system.step_size
            folders[name] = [Path(f).name for f in result["files"]]
        matches = match_gains(all_runs["paper-bounded"], fmu_dir, ablation_overrides("paper-bounded", ablation))
        evidence = Evidence(all_runs, {k: m.gain for k, m in matches.items()}, scenario_facts(all_runs))
        rows = evaluate_claims(evidence)
        mechanism = ABLATIONS[ablation] if ablation else None
        if findings is None:
            findings = [] if ablation else [ringing_finding(ringing_study())]
        outputs.path("summary.md").write_text(summary_markdown(rows, steps, mechanism, findings))
        searches = {k: {**m.__dict__, "bracket": list(m.bracket)} for k, m in matches.items()}
        ok = accepted(rows)
        summary = {"ablation": ablation, "accepted": ok, "claims": rows, "gain_searches": searches}
        write_json(outputs.path("summary.json"), summary)
    return {
        "out": str(out),
        "summary": str(out / "summary.md"),
        "scenarios": {name: {"folder": str(out / name), "files": files} for name, files in folders.items()},
        "accepted": ok,
        "claims": rows,
        "gain_searches": matches,
    }


def where_outputs_went(result: dict) -> str:
    """The lines that tell the user where :func:`reproduce` wrote its CSVs, figures and summary."""
    lines = [f"results in {result['out']}/ (one folder per scenario):"]
    for scenario in result["scenarios"].values():
        files = scenario["files"]
        csvs = [f for f in files if f.endswith(".csv")]
        pngs = [f for f in files if f.endswith(".png")]
        lines.append(f"  {scenario['folder']}/: {', '.join(csvs)}, metrics.json and {len(pngs)} figures (*.png)")
    lines.append(f"summary: {result['summary']} (and summary.json)")
    return "\n".join(lines)
