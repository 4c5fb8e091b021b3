"""`dmp-cosim reproduce`: every scenario of the paper, and results/paper/summary.md (paper vs ours).

Each claim is one row: what the paper says, the value we measure, the tolerance we hold it to
(DESIGN §5) and pass/fail.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from co_sim.metrics import apparent_stiffness, phase_change_while_stopped, rms, tracking_error
from co_sim.run import run_scenario
from co_sim.scenarios import PAPER_SCENARIOS, write_json

MM = 1e3


@dataclass(frozen=True)
class Claim:
    scenario: str
    claim: str
    paper: str
    tolerance: str
    measure: Callable[[dict], float]  # runs {scheme: Results} -> value
    unit: str
    passes: Callable[[float], bool]


def _final_et(scheme):
    return lambda runs: MM * float(tracking_error(runs[scheme])[-1])


def _rms_et_after(scheme, t0):
    return lambda runs: MM * rms(tracking_error(runs[scheme])[runs[scheme].time > t0])


def _final_to_goal(scheme, goal):
    return lambda runs: MM * float(((runs[scheme]["Arm.p"][-1] - goal) ** 2).sum() ** 0.5)


def _ka(scheme):
    return lambda runs: apparent_stiffness(runs[scheme])


def _needed_kd(runs):
    """K_d the conventional scheme needs for the proposed RMS error, scaling e_t ~ F / K_d (omega << omega_n)."""
    conv = rms(tracking_error(runs["conventional"])[runs["conventional"].time > 6.0])
    prop = rms(tracking_error(runs["proposed"])[runs["proposed"].time > 6.0])
    return 100.0 * conv / prop


def _stiff_vs_proposed(runs):
    return MM * rms(tracking_error(runs["bounded"])[runs["bounded"].time > 6.0])


def _human_stop(runs):
    change = phase_change_while_stopped(runs["proposed"], c_sig=0.05, until=8.0)["relative_change"]
    return float("nan") if change is None else 100.0 * change


PANDA_GOAL = (0.55, -0.065, 0.56)
CART_GOAL = (0.4, 0.2, 0.2)

CLAIMS = (
    Claim(
        "paper-bounded",
        "proposed: final tracking error |p - y_d|",
        "≈ 0.4 mm",
        "< 1 mm",
        _final_et("proposed"),
        "mm",
        lambda v: v < 1.0,
    ),
    Claim(
        "paper-bounded",
        "proposed: RMS tracking error for t > 6 s",
        "≲ 1 mm after a fast transient",
        "< 2 mm",
        _rms_et_after("proposed", 6.0),
        "mm",
        lambda v: v < 2.0,
    ),
    Claim(
        "paper-bounded",
        "conventional: final tracking error",
        "≈ 20 mm (Fig. 4)",
        "> 15 mm",
        _final_et("conventional"),
        "mm",
        lambda v: v > 15.0,
    ),
    Claim(
        "paper-bounded",
        "K_d the conventional scheme needs for the proposed RMS error (linear estimate)",
        "25000 (raised from 200)",
        "≤ 25000: the paper's gain suffices",
        _needed_kd,
        "N/m",
        lambda v: v <= 25000.0,
    ),
    Claim(
        "paper-stiff-conventional",
        "conventional with K_d = 25000: RMS tracking error for t > 6 s",
        "same magnitude as the proposed",
        "< 2 mm (the proposed's bound)",
        _stiff_vs_proposed,
        "mm",
        lambda v: v < 2.0,
    ),
    Claim(
        "paper-stiff-conventional",
        "conventional with K_d = 25000 under the 50 N collision: K_a",
        "non-compliant robot",
        "> 10 × the proposed's K_d = 100 N/m",
        _ka("collision"),
        "N/m",
        lambda v: v > 1000.0,
    ),
    Claim(
        "paper-collision",
        "proposed: apparent stiffness K_a = max|F| / max|e_t|",
        "≈ 119 N/m (≈ K_d = 100)",
        "100–140 N/m",
        _ka("proposed"),
        "N/m",
        lambda v: 100.0 <= v <= 140.0,
    ),
    Claim(
        "paper-collision",
        "proposed: final distance to the goal",
        "target reached",
        "< 1 mm",
        _final_to_goal("proposed", CART_GOAL),
        "mm",
        lambda v: v < 1.0,
    ),
    Claim(
        "experiment-payload",
        "proposed: steady-state error with an unknown 0.5 kg",
        "< 5 mm",
        "< 5 mm",
        _final_to_goal("proposed", PANDA_GOAL),
        "mm",
        lambda v: v < 5.0,
    ),
    Claim(
        "experiment-payload",
        "conventional: steady-state error with an unknown 0.5 kg",
        "≈ 45 mm (KUKA); m g / K_p ≈ 25 mm here",
        "> 20 mm",
        _final_to_goal("conventional", PANDA_GOAL),
        "mm",
        lambda v: v > 20.0,
    ),
    Claim(
        "experiment-human-stop",
        "proposed: change of s from |e| > c_sig until the hand lets go (8 s)",
        "phase stops (Fig. 12)",
        "< 5 % of s",
        _human_stop,
        "%",
        lambda v: v < 5.0,
    ),
    Claim(
        "experiment-human-stop",
        "proposed: final distance to the goal with the 0.5 kg weight on",
        "target reached accurately",
        "< 2 mm",
        _final_to_goal("proposed", PANDA_GOAL),
        "mm",
        lambda v: v < 2.0,
    ),
    Claim(
        "experiment-contact",
        "proposed: apparent stiffness under the 30 N push",
        "≈ 236 N/m (K_p = 200)",
        "within 30 % of K_p: 140–260 N/m",
        _ka("proposed"),
        "N/m",
        lambda v: 140.0 <= v <= 260.0,
    ),
)


def evaluate_claims(all_runs: dict[str, dict]) -> list[dict]:
    rows = []
    for c in CLAIMS:
        value = float(c.measure(all_runs[c.scenario]))
        rows.append(
            {
                "scenario": c.scenario,
                "claim": c.claim,
                "paper": c.paper,
                "ours": value,
                "unit": c.unit,
                "tolerance": c.tolerance,
                "pass": bool(c.passes(value)),
            }
        )
    return rows


def summary_markdown(rows: list[dict]) -> str:
    lines = [
        "# The paper reproduced: Vlachos & Doulgeri, coupled DMP",
        "",
        "Made by `dmp-cosim reproduce` (co-simulation of the built FMUs on fmpy, 1 ms steps).",
        "",
        "| scenario | claim | paper | ours | tolerance | result |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        value = f"{r['ours']:.4g} {r['unit']}"
        claim, paper, tolerance = (str(r[k]).replace("|", "\\|") for k in ("claim", "paper", "tolerance"))
        lines.append(
            f"| {r['scenario']} | {claim} | {paper} | {value} | {tolerance} | {'pass' if r['pass'] else '**FAIL**'} |"
        )
    passed = sum(r["pass"] for r in rows)
    lines += ["", f"{passed} of {len(rows)} claims pass.", ""]
    return "\n".join(lines)


def reproduce(out_dir: str | Path = "results/paper", fmu_dir: str | Path = "build/fmus", progress: bool = True) -> dict:
    """Run every paper scenario into ``out_dir/<scenario>/`` and write ``summary.md`` / ``summary.json``."""
    out = Path(out_dir)
    all_runs = {}
    for name in PAPER_SCENARIOS:
        result = run_scenario(name, out / name, fmu_dir=fmu_dir, progress=progress)
        all_runs[name] = result["runs"]
    rows = evaluate_claims(all_runs)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "summary.md.partial"
    tmp.write_text(summary_markdown(rows))
    tmp.replace(out / "summary.md")
    write_json(out / "summary.json", {"claims": rows})
    return {"summary": str(out / "summary.md"), "passed": sum(r["pass"] for r in rows), "claims": rows}
