"""The plot of a sweep: each y metric against the x axis, one series per scheme, with the analysis."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from co_sim.sweep.analysis import linear_rms_prediction, reference_marks
from co_sim.sweep.plan import Plan, _variables

#: how the plot shows each metric: label, unit, factor from SI
METRIC_LABELS = {
    "max_tracking_error_m": ("max |p - y_d|", "mm", 1e3),
    "rms_tracking_error_m": ("RMS |p - y_d|", "mm", 1e3),
    "final_tracking_error_m": ("final |p - y_d|", "mm", 1e3),
    "final_distance_to_goal_m": ("final |p - g|", "mm", 1e3),
    "apparent_stiffness_N_per_m": ("K_a = max|F| / max|e_t|", "N/m", 1.0),
    "max_force_N": ("max |F|", "N", 1.0),
    "phase_stopped_s": ("phase stopped (tau_a > 2 tau)", "s", 1.0),
    "final_phase": ("final phase s", "-", 1.0),
}


def _axis_label(plan: Plan, key: str) -> str:
    """``Disturbance.sine_omega [rad/s]``: the axis key with the FMU's unit and description."""
    axis = next(a for a in plan.spec.axes if a.key == key)
    c = next(iter(plan.base.values())).component(axis.component)
    variables = _variables(plan.fmu_dir, c.fmu)
    v = variables.get(axis.parameter) or variables.get(f"{axis.parameter}[{axis.index or 1}]")
    unit = f" [{v.unit}]" if v is not None and v.unit else ""
    return f"{key}{unit}: {v.description}" if v is not None and v.description else f"{key}{unit}"


def plot_sweep(plan: Plan, rows: list[dict], path: Path) -> Path:
    """The plot of :func:`sweep_figure` saved as a PNG at ``path``."""
    from co_sim.simulation.figures import _save

    return _save(sweep_figure(plan, rows), path)


def sweep_figure(plan: Plan, rows: list[dict]) -> object:
    """Each y metric against the x axis, one series per scheme (and per value of the other axes);
    the analysis marks and the band beyond its threshold within the swept range (a matplotlib Figure)."""
    from co_sim.simulation.figures import COLORS, _plt

    plt = _plt()
    spec, ps = plan.spec, plan.spec.plot
    others = [k for k in spec.axis_keys if k != ps.x]
    theory = (
        ps.x == "Disturbance.sine_omega"
        and all(s.component("Controller").parameters.get("law") == "inverse_dynamics" for s in plan.base.values())
        and set(plan.schemes) >= {"proposed", "conventional"}
    )
    n_panels = len(ps.y) + (1 if ps.ratio else 0)
    fig, axes = plt.subplots(n_panels, 1, figsize=(8, 2.6 * n_panels + 0.8), sharex=True, squeeze=False)
    axes = axes[:, 0]
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault((row["scheme"], *(json.dumps(row[k]) for k in others)), []).append(row)
    line = spec.method == "grid" and len(groups) <= 12
    for key, group in groups.items():
        scheme = key[0]
        label = scheme + "".join(f", {k} = {json.loads(v)}" for k, v in zip(others, key[1:]))
        ok = sorted((r for r in group if r["status"] == "ok"), key=lambda r: r[ps.x])
        xs = [r[ps.x] for r in ok]
        for ax, metric in zip(axes, ps.y):
            scale = METRIC_LABELS[metric][2]
            ys = [r[metric] * scale for r in ok]
            style = "o-" if line else "o"
            ax.plot(xs, ys, style, ms=3.5, lw=1.2, color=COLORS.get(scheme) if not others else None, label=label)
    failed = [r for r in rows if r["status"] != "ok"]
    for ax in axes[: len(ps.y)]:
        if failed:
            ax.plot(
                [r[ps.x] for r in failed],
                [0.0] * len(failed),
                "x",
                color="C3",
                transform=ax.get_xaxis_transform(),
                clip_on=False,
                label=f"{len(failed)} failed (status error / diverged)",
            )
    if theory:
        lo, hi = min(r[ps.x] for r in rows), max(r[ps.x] for r in rows)
        grid = np.geomspace(lo, hi, 200) if lo > 0 else np.linspace(lo, hi, 200)
        curves = {}
        for scheme, coupling in (("proposed", True), ("conventional", False)):
            system = plan.base[scheme]
            curves[scheme] = np.array([linear_rms_prediction(system, coupling, w, plan.rms_after) for w in grid])
            if "rms_tracking_error_m" in ps.y:
                ax = axes[ps.y.index("rms_tracking_error_m")]
                ax.plot(grid, curves[scheme] * 1e3, "--", lw=1, color=COLORS.get(scheme), label=f"{scheme}: eq. (17)")
        if ps.ratio:
            axes[-1].plot(
                grid, curves["proposed"] / curves["conventional"], "k--", lw=1, label="linear analysis, eq. (17)"
            )
    if ps.ratio:
        ax, metric = axes[-1], ps.y[0]
        by_point = {}
        for r in rows:
            if r["status"] == "ok":
                by_point.setdefault(r["point"], {})[r["scheme"]] = r
        pairs = sorted(
            (p["proposed"][ps.x], p["proposed"][metric] / p["conventional"][metric])
            for p in by_point.values()
            if "proposed" in p and "conventional" in p and p["conventional"][metric]
        )
        if pairs:
            ax.plot(*zip(*pairs), "o", ms=3.5, color="C0", label="co-simulation")
        ax.axhline(1.0, color="0.5", lw=0.8)
        ax.set(ylabel=f"proposed / conventional\n{METRIC_LABELS[metric][0]}")
    # The analysis marks hold for the base parameters: drawn only when no other axis sweeps the
    # Controller, and only inside the swept range; the band runs from the threshold (colour C1) to the
    # largest swept value, its label counting the swept values inside it.
    swept = sorted({r[ps.x] for r in rows})
    lo, hi = swept[0], swept[-1]
    theory_marks = [] if any(a.component == "Controller" for a in spec.axes) else reference_marks(plan)
    for mx, label, color in [*theory_marks, *((x, lb, "C2") for x, lb in ps.marks)]:
        if not lo <= mx <= hi:
            continue
        for i, ax in enumerate(axes):
            ax.axvline(mx, color=color, ls=":", lw=1.2, label=label if i == 0 else None)
        if color == "C1":
            inside = sum(1 for x in swept if x >= mx)
            band = f"beyond it: {ps.x} {mx:.3g} to {hi:.3g}, {inside} of {len(swept)} swept values"
            for i, ax in enumerate(axes):
                ax.axvspan(mx, hi, color="C1", alpha=0.08, lw=0, label=band if i == 0 else None)
    for ax, metric in zip(axes, ps.y):
        name, unit, _ = METRIC_LABELS[metric]
        if metric == "rms_tracking_error_m":
            name += f" (t > {plan.rms_after:g} s)"
        ax.set(ylabel=f"{name} [{unit}]")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.4)
        if ps.log_x:
            ax.set_xscale("log")
    if ps.log_y:
        for ax in axes[: len(ps.y)]:
            ax.set_yscale("log")
    axes[0].legend(fontsize=7, loc="best")
    if ps.ratio:
        axes[-1].legend(fontsize=7, loc="best")
    axes[0].set_title(f"{spec.title}\n({plan.scenario_name}, {len(rows)} cases)", fontsize=10)
    axes[-1].set(xlabel=_axis_label(plan, ps.x))
    return fig
