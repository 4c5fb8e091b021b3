"""The claims table of `dmp-cosim reproduce`: each claim of the paper, the mechanism it rests on, ours.

A claim is one row: what the paper says, the value we measure, the tolerance we hold it to
(per row) and the mechanism of the scheme it is about — "coupling" (the -k e term of eq. 9),
"phase stopping" (the sigmoid tau_a of eq. 8), "compliance" (the low target stiffness K_d of
eq. 10) or "baseline" (a fact of the stiff conventional scheme that no ablation changes). With
that mechanism removed (``reproduce(ablation=...)``) the row must fail; a test checks it.

A result is ``pass`` (within the tolerance of the paper's number), ``differs`` (outside it, with
a sentence ``why`` and a check that our number is the one that sentence predicts) or ``FAIL``.
Every number a row quotes beside the paper's is computed from the scenario files (``facts``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from co_sim.paper import error_dynamics
from co_sim.simulation.metrics import apparent_stiffness, phase_change_while_stopped, phase_delay, rms, tracking_error
from co_sim.simulation.results import Results
from co_sim.simulation.scenarios import load_scenario
from fmu_sources.cores.controller import task_gains
from fmu_sources.interface import catalogue
from plant.robots import load_robot

MM = 1e3
#: the paper's stiff conventional gain (Sec. IV: "from 200 to 25000")
PAPER_STIFF_KD = 25000.0
#: end of the motion (tau = 4 s) and of its transient in paper-bounded: the "after the transient" window
TRANSIENT_END = 6.0
MECHANISMS = ("coupling", "phase stopping", "compliance", "baseline")

#: the tracking-error measures the conventional K_d is matched on: name -> (description, f(t, |e_t|))
GAIN_METRICS: dict[str, tuple[str, Callable[[np.ndarray, np.ndarray], float]]] = {
    "rms": (f"RMS |e_t| for t > {TRANSIENT_END:g} s", lambda t, et: rms(et[t > TRANSIENT_END])),
    "max": (f"max |e_t| for t > {TRANSIENT_END:g} s", lambda t, et: float(et[t > TRANSIENT_END].max())),
    "final": ("final |e_t|", lambda t, et: float(et[-1])),
}


def gain_metric(name: str, r: Results) -> float:
    """One of :data:`GAIN_METRICS` on a run (m)."""
    return GAIN_METRICS[name][1](r.time, tracking_error(r))


@dataclass(frozen=True)
class Evidence:
    """What the claims are measured on: the runs {scenario: {scheme: Results}}, the conventional
    gains found by search {metric: K_d} and the numbers computed from the scenarios (``facts``)."""

    runs: dict[str, dict[str, Results]]
    gains: dict[str, float]
    facts: dict[str, float]


@dataclass(frozen=True)
class Claim:
    scenario: str
    claim: str
    mechanism: tuple[str, ...]
    paper: str  # may name facts: "{mg_over_Kp_mm:.1f}"
    #: where the paper's value comes from: "text (Sec. …: '…')", "figure N (read off the plot)" or
    #: "inferred (how)"
    source: str
    tolerance: str
    unit: str
    measure: Callable[[Evidence], float]
    passes: Callable[[float, dict], bool]
    why: str | None = None  # why ours differs from the paper's number
    explained: Callable[[float, dict], bool] | None = None  # the check that ``why`` holds


def _controller(name: str, scheme: str | None = None) -> dict:
    scenario = load_scenario(name)
    system = scenario.scheme_system(scheme) if scheme else scenario.system
    return system.component("Controller").parameters


def _stop_time(name: str) -> float:
    """Quasi-static time the half-sine push holds |e| = |F| / K above c_sig: T (1 - (2/pi) asin(c_sig K / F)),
    K the stiffness of the scenario's law (K_d of eq. 10, K_p of Sec. V)."""
    system = load_scenario(name).system
    c = system.component("Controller").parameters
    pulse = np.asarray(system.component("Disturbance").parameters["pulse_F"], dtype=float)
    axis = int(np.argmax(np.abs(pulse)))
    ratio = float(c["c_sig"]) * float(task_gains(c)[0][axis]) / float(np.abs(pulse).max())
    duration = float(system.component("Disturbance").parameters["pulse_duration"])
    return duration * (1.0 - 2.0 / math.pi * math.asin(min(ratio, 1.0)))


def _linear_gain(name: str, F: np.ndarray, t: np.ndarray) -> float:
    """The conventional K_d that matches the proposed on metric ``name`` in the linear dynamics (10), (17)."""
    c = _controller("paper-bounded")
    impedance = error_dynamics.TargetImpedance.of_controller(c)
    dmp = error_dynamics.VirtualDmpError.of_controller(c)
    metric = GAIN_METRICS[name][1]
    target = metric(t, error_dynamics.tracking_error(t, F, impedance, dmp, coupling=True))

    def conventional(gain: float) -> np.ndarray:
        return error_dynamics.tracking_error(t, F, impedance.stiffened(gain), dmp, coupling=False)

    K0 = float(impedance.K_d[0])
    return error_dynamics.needed_gain(lambda et: metric(t, et), target, conventional, K0 / 10, 4 * PAPER_STIFF_KD)


def scenario_facts(runs: dict[str, dict[str, Results]]) -> dict[str, float]:
    """The numbers the rows quote beside the paper's, from the scenario files (nominal parameters)."""
    bounded = load_scenario("paper-bounded").system
    c = bounded.component("Controller").parameters
    dist = bounded.component("Disturbance").parameters
    F0, A, K = (np.asarray(v, dtype=float) for v in (dist["sine_F0"], dist["sine_A"], c["K_d"]))
    omega, phi, T = float(dist["sine_omega"]), float(dist.get("sine_phi", 0.0)), bounded.stop_time
    dmp = error_dynamics.VirtualDmpError.of_controller(c)
    lag = abs(dmp.coupled_response(1j * omega))
    panda = load_scenario("experiment-payload").system
    payload = float(panda.component("Arm").parameters["payload_mass"])
    gravity = float(np.linalg.norm(load_robot(catalogue.fmu(panda.component("Arm").fmu).robot).model.gravity.linear))
    Kp = float(task_gains(panda.component("Controller").parameters)[0][2])
    r = runs["paper-bounded"]["proposed"]
    planned_speed = _planned_peak_speed("experiment-human-stop")
    facts = {
        "F_T_over_Kd_mm": MM * float(np.linalg.norm((F0 + A * math.sin(omega * T + phi)) / K)),
        "Kd": float(K[0]),
        "Kd_stiff": float(_controller("paper-stiff-conventional")["K_d"][0]),
        "Kp": Kp,
        "Kp_1_4": 1.4 * Kp,
        "Kd_1_4": 1.4 * float(K[0]),
        "omega": omega,
        "wn2": dmp.omega_n2,
        "dmp_lag": lag,
        "collision_stop_s": _stop_time("paper-collision"),
        "contact_stop_s": _stop_time("experiment-contact"),
        "mg_over_Kp_mm": MM * payload * gravity / Kp,
        "payload": payload,
        "c_sig_human_mm": MM * float(_controller("experiment-human-stop")["c_sig"]),
        "planned_speed": planned_speed,
        "planned_speed_3": 3.0 * planned_speed,
    }
    facts["stiff_Ka_min"] = 10.0 * facts["Kd"]
    for name in GAIN_METRICS:
        facts[f"gain_{name}_linear"] = _linear_gain(name, r["Disturbance.F"], r.time)
    return facts


def _final_et(scenario, scheme):
    return lambda ev: MM * float(tracking_error(ev.runs[scenario][scheme])[-1])


def _rms_after(scenario, scheme):
    return lambda ev: MM * gain_metric("rms", ev.runs[scenario][scheme])


def _final_to_goal(scenario, scheme):
    def measure(ev: Evidence) -> float:
        goal = np.asarray(_controller(scenario, scheme)["g"], dtype=float)
        return MM * float(np.linalg.norm(ev.runs[scenario][scheme]["Arm.p"][-1] - goal))

    return measure


def _ka(scenario, scheme):
    return lambda ev: apparent_stiffness(ev.runs[scenario][scheme])


def _delay(scenario):
    def measure(ev: Evidence) -> float:
        runs = ev.runs[scenario]
        return phase_delay(runs["proposed"], runs["undisturbed"], at=runs["proposed"].time[-1])

    return measure


def _human_stop(ev: Evidence) -> float:
    c_sig = float(_controller("experiment-human-stop", "proposed")["c_sig"])
    off = float(load_scenario("experiment-human-stop").system.component("Disturbance").parameters["hand_off"])
    change = phase_change_while_stopped(ev.runs["experiment-human-stop"]["proposed"], c_sig=c_sig, until=off)
    return math.nan if change["relative_change"] is None else 100.0 * change["relative_change"]


def _speed_after_release(ev: Evidence) -> float:
    """max |v| of the proposed run after the hand's release (hand_off)."""
    off = float(load_scenario("experiment-human-stop").system.component("Disturbance").parameters["hand_off"])
    r = ev.runs["experiment-human-stop"]["proposed"]
    return float(np.linalg.norm(r["Arm.v"][r.time > off], axis=1).max())


def _planned_peak_speed(name: str) -> float:
    """Peak speed of the planned minimum-jerk motion, 1.875 |g - p0| / tau (Flash & Hogan 1985), with p0
    the arm's start (its forward kinematics at q0)."""
    system = load_scenario(name).system
    c = system.component("Controller").parameters
    arm = system.component("Arm")
    robot = load_robot(catalogue.fmu(arm.fmu).robot)
    q0 = np.asarray(arm.parameters.get("q0", robot.q_home), dtype=float)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q0)
    p0 = data.oMf[robot.end_effector_id].translation
    return 1.875 * float(np.linalg.norm(np.asarray(c["g"], dtype=float) - p0)) / float(c["tau_dmp"])


def _gain(metric):
    return lambda ev: ev.gains.get(metric, math.nan)


def _within(lo: float, hi: float) -> Callable[[float, dict], bool]:
    return lambda v, facts: lo <= v <= hi


def _near(fact: str, rel: float) -> Callable[[float, dict], bool]:
    return lambda v, facts: abs(v - facts[fact]) <= rel * abs(facts[fact])


def _gain_claim(metric: str) -> Claim:
    what = GAIN_METRICS[metric][0]
    return Claim(
        "paper-bounded",
        f"K_d the conventional scheme needs to match the proposed's {what} (found by search, D_d ∝ √K_d)",
        ("coupling",),
        "25000 (raised from 200; 'the same magnitude of tracking errors')",
        "text (Sec. IV: 'we had to increase the robot control gain from 200 to 25000')",
        "within a factor 2 of 25000",
        "N/m",
        _gain(metric),
        _within(PAPER_STIFF_KD / 2, 2 * PAPER_STIFF_KD),
        why=(
            "The proposed's residual is the virtual DMP's lag on the ω = {omega:g} rad/s sinusoid, "
            "|1 - H2(jω)| = {dmp_lag:.2f} of the F/K_d error (eq. 17, ω_n2 = √k/τ = {wn2:g} rad/s), not zero, "
            f"so the least gain that matches it is the {{gain_{metric}_linear:.0f}} N/m the linear dynamics "
            "(10), (17) give; the paper's 25000 overshoots it (the stiff row below is far more accurate than the "
            "proposed). A consistency check only: under inverse dynamics on its exact model the cartesian3 plant "
            "is that linear model, so the search and the linear gain agree by construction."
        ),
        explained=_near(f"gain_{metric}_linear", 0.10),
    )


CLAIMS = (
    Claim(
        "paper-bounded",
        "proposed: final tracking error |p - y_d|",
        ("coupling",),
        "≈ 0.4 mm",
        "figure 4 (its zoom, read off the plot; the text: 'practically a zero tracking error')",
        "< 1 mm",
        "mm",
        _final_et("paper-bounded", "proposed"),
        lambda v, f: v < 1.0,
    ),
    Claim(
        "paper-bounded",
        f"proposed: RMS tracking error for t > {TRANSIENT_END:g} s",
        ("coupling",),
        "≲ 1 mm after a fast transient",
        "figure 4 (read off the plot); the text (Sec. IV): 'practically a zero tracking error is achieved after a"
        " fast transient'",
        "< 2 mm",
        "mm",
        _rms_after("paper-bounded", "proposed"),
        lambda v, f: v < 2.0,
    ),
    Claim(
        "paper-bounded",
        "conventional: final tracking error, the low stiffness's F/K_d",
        ("compliance",),
        "≈ 20 mm (Fig. 4); |F(T)|/K_d = {F_T_over_Kd_mm:.1f} mm",
        "figure 4 (read off the plot; the text gives no number)",
        "15–25 mm (Fig. 4 read to ±25 %)",
        "mm",
        _final_et("paper-bounded", "conventional"),
        _within(15.0, 25.0),
    ),
    *(_gain_claim(metric) for metric in GAIN_METRICS),
    Claim(
        "paper-stiff-conventional",
        f"conventional with K_d = 25000: RMS tracking error for t > {TRANSIENT_END:g} s (baseline: the stiff "
        "scheme, which no ablation changes)",
        ("baseline",),
        "same magnitude as the proposed",
        "text (Sec. IV: 'To achieve the same magnitude of tracking errors')",
        "< 2 mm (the proposed's bound)",
        "mm",
        _rms_after("paper-stiff-conventional", "bounded"),
        lambda v, f: v < 2.0,
    ),
    Claim(
        "paper-stiff-conventional",
        "conventional with K_d = 25000 under the 50 N collision: K_a (baseline: the stiff scheme)",
        ("baseline",),
        "non-compliant robot",
        "text (Sec. IV: 'resulting to a non-compliant robot under collisions')",
        "> 10 × the compliant K_d: > {stiff_Ka_min:.0f} N/m",
        "N/m",
        _ka("paper-stiff-conventional", "collision"),
        lambda v, f: v > f["stiff_Ka_min"],
    ),
    Claim(
        "paper-collision",
        "proposed: apparent stiffness K_a = max|F| / max|e_t|; without the phase stop the coupling stiffens it",
        ("phase stopping", "compliance"),
        "≈ 119 N/m (≈ K_d = {Kd:.0f})",
        "text (Sec. IV: 'approximately K_a = 119N/m')",
        "K_d to 1.4 K_d: {Kd:.0f}–{Kd_1_4:.0f} N/m",
        "N/m",
        _ka("paper-collision", "proposed"),
        lambda v, f: f["Kd"] <= v <= 1.4 * f["Kd"],
    ),
    Claim(
        "paper-collision",
        "proposed: delay of the phase s behind the undisturbed run (y waits while pushed, then resumes)",
        ("phase stopping",),
        "y slows down during the force (Fig. 8); |F|/K_d > c_sig for {collision_stop_s:.2f} s",
        "figure 8 and the text (Sec. IV: 'the evolution of y slows down during the external force exertion');"
        " no number",
        "0.5–1.5 × {collision_stop_s:.2f} s",
        "s",
        _delay("paper-collision"),
        lambda v, f: 0.5 * f["collision_stop_s"] <= v <= 1.5 * f["collision_stop_s"],
    ),
    Claim(
        "experiment-payload",
        "proposed: steady-state error with an unknown {payload:g} kg",
        ("coupling",),
        "< 5 mm",
        "text (Sec. V: 'the low tracking error (< 5mm) at steady state')",
        "< 5 mm",
        "mm",
        _final_to_goal("experiment-payload", "proposed"),
        lambda v, f: v < 5.0,
    ),
    Claim(
        "experiment-payload",
        "conventional: steady-state error with an unknown {payload:g} kg, the low stiffness's m g / K_p",
        ("compliance",),
        "≈ 45 mm (KUKA)",
        "text (Sec. V: 'the conventional scheme with errors in the range of 4.5 cm')",
        "within 25 % of 45 mm",
        "mm",
        _final_to_goal("experiment-payload", "conventional"),
        _within(0.75 * 45.0, 1.25 * 45.0),
        why=(
            "The paper says the x and y disturbances of Fig. 9 'are mainly due to the robot's uncompensated "
            "dynamics' and that the conventional scheme, 'with errors in the range of 4.5 cm', collides 'with the "
            "target tin'. Our Panda model has the unknown payload and joint friction (zero at rest), exact arm "
            "dynamics otherwise and no tin, so at rest its error is the payload's weight over the gain, "
            "m g / K_p = {mg_over_Kp_mm:.1f} mm (checked within 5 %). Conjecture, not shown by the model: the "
            "rest of the 4.5 cm is the KUKA's uncompensated dynamics and the collision."
        ),
        explained=_near("mg_over_Kp_mm", 0.05),
    ),
    Claim(
        "experiment-human-stop",
        "proposed: change of s from |e| > c_sig until the hand lets go",
        ("phase stopping",),
        "phase stops (Fig. 12)",
        "figure 12 and the text (Sec. V: 'Notice the phase stopping effect'); no number",
        "< 5 % of s (free: ≈ 80 %)",
        "%",
        _human_stop,
        lambda v, f: v < 5.0,
    ),
    Claim(
        "experiment-human-stop",
        "proposed: final distance to the goal with the {payload:g} kg weight on",
        ("coupling",),
        "target reached accurately",
        "text (Sec. V: 'reaching accurately the target (Figure 12)'); no number",
        "< 2 mm",
        "mm",
        _final_to_goal("experiment-human-stop", "proposed"),
        lambda v, f: v < 2.0,
    ),
    Claim(
        "experiment-human-stop",
        "proposed: peak end-effector speed after the hand lets go (the motion resumes where it stopped)",
        ("phase stopping",),
        "the robot resumes its motion (Fig. 12); planned peak speed {planned_speed:.3f} m/s",
        "figure 12 and the text (Sec. V: 'the response is following the desired'); no number",
        "< 3 × the planned peak speed: < {planned_speed_3:.2f} m/s",
        "m/s",
        _speed_after_release,
        lambda v, f: v < 3.0 * f["planned_speed"],
    ),
    Claim(
        "experiment-contact",
        "proposed: apparent stiffness under the 30 N push (the joint friction resists it too)",
        ("compliance",),
        "≈ 236 N/m (K_p = {Kp:.0f})",
        "text (Sec. V: 'approximately at K_a = 236N/m')",
        "K_p to 1.4 K_p, as the simulation's row: {Kp:.0f}–{Kp_1_4:.0f} N/m",
        "N/m",
        _ka("experiment-contact", "proposed"),
        lambda v, f: f["Kp"] <= v <= 1.4 * f["Kp"],
    ),
    Claim(
        "experiment-contact",
        "proposed: delay of the phase s behind the undisturbed run (the phase stops while pushed)",
        ("phase stopping",),
        "phase stopping effect (Fig. 14); |F|/K_p > c_sig for {contact_stop_s:.2f} s",
        "figure 14 and the text (Sec. V: 'Notice the phase stopping effect'); no number",
        "0.5–1.5 × {contact_stop_s:.2f} s",
        "s",
        _delay("experiment-contact"),
        lambda v, f: 0.5 * f["contact_stop_s"] <= v <= 1.5 * f["contact_stop_s"],
    ),
)


def evaluate_claims(evidence: Evidence) -> list[dict]:
    """One row per claim: scenario, claim, mechanism, paper, source, ours, unit, tolerance, result, why."""
    facts = evidence.facts
    rows = []
    for c in CLAIMS:
        value = float(c.measure(evidence))
        if c.passes(value, facts):
            result, why = "pass", ""
        elif c.why is not None and c.explained is not None and c.explained(value, facts):
            result, why = "differs", c.why.format(**facts)
        else:
            result, why = "FAIL", ""
        rows.append(
            {
                "scenario": c.scenario,
                "claim": c.claim.format(**facts),
                "mechanism": ", ".join(c.mechanism),
                "paper": c.paper.format(**facts),
                "source": c.source,
                "ours": value,
                "unit": c.unit,
                "tolerance": c.tolerance.format(**facts),
                "result": result,
                "why": why,
            }
        )
    return rows


def accepted(rows: list[dict]) -> bool:
    """Every row passes or differs with its reason shown."""
    return all(r["result"] == "pass" or (r["result"] == "differs" and r["why"]) for r in rows)


def summary_markdown(
    rows: list[dict],
    steps: dict[str, float],
    ablation: str | None = None,
    findings: Sequence[str] = (),
) -> str:
    """summary.md: the table, then one paragraph per finding under "Findings"."""
    step_text = ", ".join(f"{name} {1e3 * h:g} ms" for name, h in steps.items())
    lines = [
        "# The paper reproduced: Vlachos & Doulgeri, coupled DMP",
        "",
        f"Made by `dmp-cosim reproduce` (co-simulation of the built FMUs on fmpy; steps: {step_text}).",
        "",
    ]
    if ablation:
        lines += [f"**Ablation: {ablation} removed** (every scheme); the rows about it must fail.", ""]
    lines += [
        "| scenario | claim | mechanism | paper | paper's value from | ours | tolerance | result | why |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = [str(r[k]).replace("|", "\\|") for k in ("scenario", "claim", "mechanism", "paper", "source")]
        cells.append(f"{r['ours']:.4g} {r['unit']}")
        cells.append(str(r["tolerance"]).replace("|", "\\|"))
        cells.append({"pass": "pass", "differs": "differs"}.get(r["result"], "**FAIL**"))
        cells.append(str(r["why"]).replace("|", "\\|"))
        lines.append("| " + " | ".join(cells) + " |")
    counts = {k: sum(r["result"] == k for r in rows) for k in ("pass", "differs", "FAIL")}
    lines += [
        "",
        f"{counts['pass']} of {len(rows)} claims pass, {counts['differs']} differ from the paper for the reason "
        f"given, {counts['FAIL']} fail.",
        "",
    ]
    if findings:
        lines += ["## Findings", ""]
        for paragraph in findings:
            lines += [paragraph, ""]
    return "\n".join(lines)
