"""The figures users get from ``dmp-cosim run`` and ``sweep``, and the external-force estimate they show.

The scenarios are co-simulated once per module through :func:`co_sim.simulation.scenario_run.run_scenario` on the built
FMUs (which also writes the PNGs); the figure functions are then inspected as matplotlib objects.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.signal import lfilter

from co_sim.simulation import figures
from co_sim.simulation.force_estimate import DEFAULT_GAIN, estimated_force, momentum_observer, tip_force
from co_sim.simulation.metrics import tracking_error
from co_sim.simulation.results import Results
from co_sim.simulation.scenario_run import CONTACT_AXIS, run_scenario
from co_sim.simulation.scenarios import load_scenario, run_scheme
from co_sim.sweep import GRAVITY, load_spec, plan_sweep, read_table, reference_marks, sweep_figure
from plant.robots import load_robot
from tests.fmu_fixtures import FMU_DIR, ROOT, build_all

SCENARIOS = ("paper-bounded", "paper-collision", "paper-stiff-conventional", "experiment-payload", "experiment-contact")


@pytest.fixture(scope="module")
def done(tmp_path_factory) -> dict[str, dict]:
    """Each scenario of SCENARIOS run as ``dmp-cosim run`` runs it (CSV, metrics, PNGs)."""
    build_all()
    out = tmp_path_factory.mktemp("runs")
    return {s: run_scenario(s, out_dir=out / s, fmu_dir=FMU_DIR, progress=False) for s in SCENARIOS}


@pytest.fixture(autouse=True)
def close_figures():
    """The tests inspect the returned Figures; close them so later tests do not inherit them."""
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


def _main(d: dict) -> dict[str, Results]:
    return {k: v for k, v in d["runs"].items() if k != "undisturbed"}


def _lines(ax) -> dict[str, object]:
    return {line.get_label(): line for line in ax.get_lines() if not line.get_label().startswith("_")}


def _payload_weight() -> float:
    """m g of experiment-payload's unknown payload, g from the robot model's gravity."""
    m = load_scenario("experiment-payload").system.component("Arm").parameters["payload_mass"]
    return m * -load_robot("panda").model.gravity.linear[2]


# ---- the force estimate -------------------------------------------------------------------------


def test_run_writes_every_figure(done):
    for name, d in done.items():
        pngs = sorted(p.name for p in (ROOT / d["out"]).glob("*.png"))
        expected = {"disturbance", "position", "tracking-error", "phase"}
        assert {p.removeprefix(f"{name}-").removesuffix(".png") for p in pngs} >= expected, name


def test_estimate_at_rest_with_payload_is_its_weight(done):
    """With the unknown 0.5 kg and no Disturbance force, the estimate at rest is -m g along z."""
    mg = _payload_weight()
    for scheme, r in _main(done["experiment-payload"]).items():
        assert not np.any(r["Disturbance.F"])
        f = estimated_force(r, "panda")[r.time > 15.0]
        assert f[:, 2] == pytest.approx(-mg, rel=0.02), scheme
        assert np.abs(f[:, :2]).max() < 0.02 * mg, scheme


def _lagged(r: Results, force: np.ndarray) -> np.ndarray:
    """``force`` through the observer's first-order lag (K_O); the torque of row k acts over step k."""
    a = np.exp(-DEFAULT_GAIN * np.diff(r.time)[0])
    lagged = np.zeros_like(force)
    lagged[1:] = lfilter([1.0 - a], [1.0, -a], force[:-1], axis=0)
    return lagged


def _friction_at_the_tip(r: Results, scenario: str) -> np.ndarray:
    """The Arm's joint friction -f_c tanh(qd / v_s) (plant.arm) as a tip force, J^{+T} tau_f."""
    arm = load_scenario(scenario).system.component("Arm").parameters
    f_c, v_s = np.asarray(arm["coulomb_friction"]), np.asarray(arm["coulomb_velocity"])
    tau_f = -f_c * np.tanh(r["Arm.qd"] / v_s)
    return tip_force(load_robot("panda"), r["Arm.q"], tau_f)


def test_estimate_without_payload_or_force_is_the_joint_friction(done):
    """No payload, no force: the nominal model is the arm but for its joint friction, so the
    estimate is that friction seen at the tip (the arm's uncompensated dynamics, as a real arm's
    estimate shows them); without the friction what is left is the sampled-data error."""
    r = done["experiment-contact"]["runs"]["undisturbed"]
    assert not np.any(r["Disturbance.F"])
    friction = _lagged(r, _friction_at_the_tip(r, "experiment-contact"))
    estimate = estimated_force(r, "panda")
    assert np.abs(friction).max() > 0.5
    assert np.abs(estimate - friction).max() < 0.03 * np.abs(friction).max()
    scenario = load_scenario("experiment-contact")
    frictionless = run_scheme(scenario, "undisturbed", FMU_DIR, overrides={"Arm.coulomb_friction": 0.0})
    assert np.abs(estimated_force(frictionless, "panda")).max() < 1e-3


def test_estimate_follows_the_push(done):
    """The 30 N push of experiment-contact: the estimate is the applied force plus the joint
    friction at the tip through the observer's first-order lag (K_O), to a few percent of the peak."""
    r = done["experiment-contact"]["runs"]["proposed"]
    applied = r["Disturbance.F"]
    f = estimated_force(r, "panda")
    peak = np.abs(applied).max()
    assert peak > 10.0
    expected = _lagged(r, applied + _friction_at_the_tip(r, "experiment-contact"))
    assert np.abs(f - expected).max() < 0.03 * peak
    assert f[:, 0].min() == pytest.approx(expected[:, 0].min(), rel=0.03)
    assert abs(r.time[np.argmin(f[:, 0])] - r.time[np.argmin(applied[:, 0])]) < 0.05


def test_estimate_bad_input_is_named(done):
    r = done["experiment-payload"]["runs"]["proposed"]
    robot = load_robot("panda")
    with pytest.raises(ValueError, match=r"tau has shape \(3, 2\)"):
        momentum_observer(robot, r.time[:3], r["Arm.q"][:3], r["Arm.qd"][:3], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="gain"):
        momentum_observer(robot, r.time[:3], r["Arm.q"][:3], r["Arm.qd"][:3], r["Controller.tau"][:3], gain=-1.0)
    no_tau = Results(["time"], r.data[:, :1])
    with pytest.raises(ValueError, match="Arm.q, Arm.qd, Controller.tau"):
        estimated_force(no_tau, "panda")


# ---- the disturbance figure ---------------------------------------------------------------------


def _disturbance(d: dict):
    main = _main(d)
    return figures.disturbance_figure(main, "t", figures.force_estimates(main, "panda", d["controllers"]))


def test_payload_disturbance_figure_shows_the_estimate(done):
    fig = _disturbance(done["experiment-payload"])
    lines = _lines(fig.axes[2])
    assert set(lines) == {"F_hat: proposed", "F_hat: conventional"}  # Disturbance.F is zero: not drawn
    for line in lines.values():
        assert line.get_ydata()[-1] == pytest.approx(-_payload_weight(), rel=0.02)
    assert "Estimated external force" in fig._suptitle.get_text()


def test_contact_disturbance_figure_shows_estimate_and_applied(done):
    fig = _disturbance(done["experiment-contact"])
    lines = _lines(fig.axes[0])
    assert set(lines) == {"F_hat: proposed", "F_hat: conventional", "applied: proposed, conventional"}
    assert lines["F_hat: proposed"].get_ydata().min() < -0.9 * 30.0
    assert "estimate F_hat" in fig._suptitle.get_text() and "applied" in fig._suptitle.get_text()


def test_cartesian3_disturbance_figure_keeps_the_applied_force(done):
    d = done["paper-bounded"]
    assert figures.force_estimates(_main(d), "cartesian3", d["controllers"]) == {}
    fig = figures.disturbance_figure(_main(d), "t")
    assert set(_lines(fig.axes[0])) == {"applied: proposed, conventional"}  # one time profile: one line


def test_stiff_conventional_disturbance_figure_shows_the_collision_pulse(done):
    """The -50 N pulse on the z panel's scale, the bounded 0.2-1.8 N on a scale of its own (right)."""
    d = done["paper-stiff-conventional"]
    fig = figures.disturbance_figure(_main(d), "t")
    z, z_right = _lines(fig.axes[2]), _lines(fig.axes[3])
    assert set(z) == {"applied: collision"} and set(z_right) == {"applied: bounded" + figures.RIGHT_SCALE}
    assert z["applied: collision"].get_ydata().min() == pytest.approx(-50.0, rel=1e-3)
    assert z_right["applied: bounded" + figures.RIGHT_SCALE].get_ydata().min() > 0.0
    assert fig.axes[3].get_shared_x_axes().joined(fig.axes[3], fig.axes[2])


def _noted(ax) -> bool:
    return any(text.get_gid() == "note" for text in ax.texts)


def _fraction_of_axis(ax, y: np.ndarray) -> float:
    """How much of the axes' visible range a curve spans (in decades on a log axis)."""
    lo, hi = ax.get_ylim()
    if ax.get_yscale() == "log":
        y = y[y > 0]
        return float(np.log10(y.max() / y.min()) / np.log10(hi / lo)) if y.size else 0.0
    return float((y.max() - y.min()) / (hi - lo))


def assert_every_panel_shows_something(fig, what: str) -> None:
    """Each panel (twin scales included) either carries a note or shows its data: some curve is not
    zero throughout, and every curve that varies spans at least 5 % of its axis (not squashed flat
    by a larger one on the same scale)."""
    fig.canvas.draw()
    for k, ax in enumerate(fig.axes):
        curves = [np.asarray(line.get_ydata(), float) for line in ax.get_lines() if len(line.get_ydata()) > 2]
        if _noted(ax) or not curves and any(a is not ax and a.bbox.bounds == ax.bbox.bounds for a in fig.axes):
            continue
        assert curves, f"{what}, panel {k}: empty, without a note"
        assert any(np.any(y != 0.0) for y in curves), f"{what}, panel {k}: zero throughout, without a note"
        for y in curves:
            if np.ptp(y) > 0.0:
                assert _fraction_of_axis(ax, y) >= 0.05, f"{what}, panel {k}: a curve squashed flat by its scale"


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_figure_shows_what_its_title_says(done, name):
    """No empty panel, no panel of zeros, no curve squashed by another's scale, no flat phase-stop
    panel, without a note saying what it would have shown (issue 24)."""
    d = done[name]
    main = _main(d)
    robot = "cartesian3" if name.startswith("paper") else "panda"
    built = {
        "disturbance": figures.disturbance_figure(main, "t", figures.force_estimates(main, robot, d["controllers"])),
        "position": figures.position_figure(main, "t"),
        "tracking-error": figures.tracking_figure(main, "t"),
        "phase": figures.phase_figure(main, "t", d["controllers"]),
    }
    if "proposed" in main:
        built["error-decomposition"] = figures.decomposition_figure(main["proposed"], "t")
    if "undisturbed" in d["runs"] and name in CONTACT_AXIS:
        built["contact-response"] = figures.contact_response_figure(d["runs"], CONTACT_AXIS[name], "t")
    for kind, fig in built.items():
        assert_every_panel_shows_something(fig, f"{name} {kind}")
    terms = [figures.stop_term(r, d["controllers"][s]).max() for s, r in main.items()]
    assert _noted(built["phase"].axes[1]) == (max(terms) < figures.PHASE_STOP_VISIBLE)


def test_the_panel_check_fails_on_the_figures_it_was_written_for():
    """A panel of zeros, and a bounded force on a pulse's scale, fail the check; noted, they pass."""
    import matplotlib.pyplot as plt

    t = np.linspace(0.0, 10.0, 101)
    fig, ax = plt.subplots()
    ax.plot(t, np.zeros_like(t))
    with pytest.raises(AssertionError, match="zero throughout"):
        assert_every_panel_shows_something(fig, "zeros")
    figures.note(ax, "F_x = 0 N throughout")
    assert_every_panel_shows_something(fig, "zeros, noted")
    fig, ax = plt.subplots()
    ax.plot(t, -50.0 * np.sin(np.pi * t / 10.0))
    ax.plot(t, 1.0 + 0.8 * np.sin(t))
    with pytest.raises(AssertionError, match="squashed"):
        assert_every_panel_shows_something(fig, "pulse and bounded")


# ---- tau_a, insets, overlapping curves ----------------------------------------------------------


@pytest.mark.parametrize("name", SCENARIOS)
def test_phase_stop_axis_reads(done, name):
    """The tau_a panel: unique tick labels, the data inside its limits, and the plotted term the one
    tau_a is made of: tau_a = tau (1 + term) wherever tau_a differs from tau by more than rounding."""
    d = done[name]
    main = _main(d)
    fig = figures.phase_figure(main, "t", d["controllers"])
    fig.canvas.draw()
    ax = fig.axes[1]
    if _noted(ax):  # the phase stop never acted: nothing drawn (test_every_figure_shows_what_its_title_says)
        assert not ax.get_lines()
        return
    lo, hi = ax.get_ylim()
    labels = [t.get_text() for t in ax.get_yticklabels() if lo <= t.get_position()[1] <= hi and t.get_text()]
    assert len(labels) >= 2 and len(labels) == len(set(labels)), labels
    for line in ax.get_lines():
        y = line.get_ydata()
        if len(y) > 2:
            assert lo <= y.min() and y.max() <= hi
    for scheme, r in main.items():
        tau = float(d["controllers"][scheme]["tau_dmp"])
        term = figures.stop_term(r, d["controllers"][scheme])
        big = (term > 1e-8) & (term < 1e12)
        assert np.allclose(r["Controller.tau_a"][big], tau * (1.0 + term[big]), rtol=1e-9, atol=0.0)


@pytest.mark.parametrize("name", ["paper-bounded", "paper-collision", "experiment-payload", "experiment-contact"])
def test_tracking_inset_zooms(done, name):
    main = _main(done[name])
    fig = figures.tracking_figure(main, "t")
    ax = fig.axes[0]
    (inset,) = ax.child_axes
    (line,) = inset.get_lines()
    t, e = line.get_data()
    lo, hi = inset.get_ylim()
    assert lo <= e.min() and e.max() <= hi
    assert (hi - lo) < 0.25 * np.subtract(*ax.get_ylim()[::-1])
    assert inset.get_xlim() == pytest.approx((t[0], t[-1]))
    r = main["proposed"]
    assert t[-1] == r.time[-1] and np.all(1e3 * tracking_error(r)[r.time >= t[0]] == e)
    (marked,) = [a for a in ax.get_children() if type(a).__name__ == "InsetIndicator"]  # the window on ax
    x, y, w, h = marked.rectangle.get_bbox().bounds
    assert (x, x + w, y, y + h) == pytest.approx((*inset.get_xlim(), lo, hi))


def test_overlapping_curves_stay_distinguishable(done):
    """Every curve of a panel differs from the others in colour, width or dashes; the desired y_d is on top."""
    for name in ("paper-bounded", "experiment-payload"):
        for fig in (
            figures.position_figure(_main(done[name]), "t"),
            figures.phase_figure(_main(done[name]), "t", done[name]["controllers"]),
        ):
            for ax in fig.axes:
                lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
                looks = {(ln.get_color(), ln.get_linewidth(), ln.get_linestyle()) for ln in lines}
                assert len(looks) == len(lines), name
                desired = [ln for ln in lines if ln.get_label().startswith("y_d")]
                if desired:
                    assert min(d.get_zorder() for d in desired) > max(
                        ln.get_zorder() for ln in lines if ln not in desired
                    )


# ---- the sweep plot -----------------------------------------------------------------------------

PAYLOAD_SWEEP = """
title = "payload band test"
scenario = "experiment-payload"
schemes = ["proposed"]
stop_time = 2.0
rms_after = 1.0

[axes]
"Arm.payload_mass" = [0.2, 0.6, 1.2, 1.5]

[plot]
x = "Arm.payload_mass"
y = ["final_distance_to_goal_m"]
"""


@pytest.fixture(scope="module")
def payload_sweep(tmp_path_factory):
    build_all()
    folder = tmp_path_factory.mktemp("sweep")
    spec = folder / "band.toml"
    spec.write_text(PAYLOAD_SWEEP)
    out = folder / "out"
    command = [sys.executable, "-m", "co_sim.cli", "sweep", str(spec), "--out", str(out), "--workers", "2"]
    command += ["--fmu-dir", str(FMU_DIR)]
    ran = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert ran.returncode == 0, ran.stderr
    assert (out / "sweep.png").is_file()
    return plan_sweep(load_spec(spec), FMU_DIR), read_table(out / "cases.csv")


def _bands(fig):
    ax = fig.axes[0]
    return [p for p in ax.patches if p.get_label() and not p.get_label().startswith("_")]


def test_sweep_band_is_the_swept_range_beyond_the_threshold(payload_sweep):
    plan, rows = payload_sweep
    (m_star, _, _) = reference_marks(plan)[0]
    c = plan.base["proposed"].component("Controller").parameters
    assert m_star == pytest.approx(float(c["c_sig"]) * float(c["K_p"][2]) / GRAVITY)
    fig = sweep_figure(plan, rows)
    (band,) = _bands(fig)
    x0, x1 = band.get_x(), band.get_x() + band.get_width()
    swept = sorted({r["Arm.payload_mass"] for r in rows})
    assert (x0, x1) == pytest.approx((m_star, max(swept)))
    inside = sum(1 for m in swept if m >= m_star)
    assert f"{inside} of {len(swept)} swept values" in band.get_label()
    assert f"{max(swept):.3g}" in band.get_label()


def test_sweep_marks_outside_the_swept_range_are_left_out(payload_sweep):
    plan, rows = payload_sweep
    (m_star, label, _) = reference_marks(plan)[0]
    light = [r for r in rows if r["Arm.payload_mass"] < m_star]
    fig = sweep_figure(plan, light)
    assert _bands(fig) == []
    assert label not in _lines(fig.axes[0])
    assert fig.axes[0].get_xlim()[1] < m_star
