"""Figures like the paper's (matplotlib, PNG), from the results of a scenario's schemes.

Each ``*_figure`` function returns a matplotlib Figure (to inspect or save);
:func:`scenario_figures` writes them all as PNGs. Where curves coincide they stay visible: the
schemes are drawn widest first, each later one narrower and dashed on top, the desired y_d black
dashed above all; a quantity shared by several schemes is drawn once, labelled with all of them.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from co_sim.simulation.force_estimate import estimated_force
from co_sim.simulation.metrics import tracking_error
from co_sim.simulation.orientation import orientation_error_to_goal
from co_sim.simulation.results import Results
from fmu_sources.compiled.phase_stop import stop_exponent, stop_length

if TYPE_CHECKING:
    from matplotlib.figure import Figure

AXES = ("x", "y", "z")
COLORS = {
    "proposed": "C0",
    "conventional": "C3",
    "undisturbed": "C2",
    "bounded": "C4",
    "collision": "C1",
    "moving-goal": "C0",
    "fixed-goal": "C2",
}
WIDTHS = (3.0, 1.7, 1.0)
DASHES = ("-", (0, (6, 2)), (0, (2, 1.5)))
DESIRED = {"color": "k", "lw": 1.0, "ls": (0, (4, 3)), "zorder": 10}
#: the tracking-error inset zooms on the time after which |e_t| stays below this share of its maximum
ZOOM_BELOW = 0.25
#: candidate inset places, axes fractions (x0, y0, width, height); the one over the fewest data points wins
INSET_PLACES = (
    (0.53, 0.47, 0.44, 0.45),
    (0.30, 0.47, 0.44, 0.45),
    (0.53, 0.27, 0.44, 0.45),
    (0.30, 0.27, 0.44, 0.45),
    (0.06, 0.47, 0.44, 0.45),
)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    """``fig`` as a PNG at ``path``, atomically: drawn into ``<path>.partial``, then renamed over ``path``
    (an interrupted save never leaves an unreadable PNG under its final name)."""
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    tmp = path.with_name(path.name + ".partial")
    try:
        fig.savefig(tmp, dpi=110, format="png")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
        _plt().close(fig)
    return path


def _style(i: int, name: str) -> dict:
    """Line style of the i-th curve of a panel: its scheme's colour, width and dashes by drawing order."""
    return {"color": COLORS.get(name, f"C{i}"), "lw": WIDTHS[i % 3], "ls": DASHES[i % 3], "zorder": 2 + i}


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal to within 1e-9 of their size: the same curve on any plot."""
    return a.shape == b.shape and np.allclose(a, b, rtol=0.0, atol=1e-9 * max(1.0, float(np.abs(a).max())))


def _distinct(runs: Mapping[str, Results], column: str) -> list[tuple[list[str], Results]]:
    """The schemes grouped by the same ``column``: [(names, the first one's results)], in run order."""
    groups: list[tuple[list[str], Results]] = []
    for name, r in runs.items():
        for names, first in groups:
            if _same(first[column], r[column]):
                names.append(name)
                break
        else:
            groups.append(([name], r))
    return groups


def _legend_above(ax, ncol: int, panels=None) -> None:
    """The legend in a row just above the axes, where it covers no curve: the labelled lines of ``ax``,
    or of every axes in ``panels``, each label once (a panel may lack a curve that is zero there, or
    draw it on its own scale)."""
    handles: dict[str, object] = {}
    for panel in panels or [ax]:
        for line in panel.get_lines():
            label = line.get_label()
            if not label.startswith("_"):
                handles.setdefault(label.removesuffix(RIGHT_SCALE), line)
    ax.legend(
        list(handles.values()),
        list(handles),
        fontsize=8,
        loc="lower left",
        bbox_to_anchor=(0.0, 1.01),
        ncol=ncol,
        frameon=False,
        borderaxespad=0,
    )


#: how the label of a curve drawn on a panel's right-hand scale ends
RIGHT_SCALE = " (right scale)"
#: curves whose peaks differ by more than this factor get their own scales
SCALE_RATIO = 10.0


def note(ax, text: str) -> None:
    """A note across the panel in place of curves that would show nothing (``gid="note"``, for tests)."""
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=9, gid="note",
            bbox={"boxstyle": "round", "facecolor": "white", "edgecolor": "0.6"})  # fmt: skip


def _draw_panel(ax, curves: list[tuple[np.ndarray, np.ndarray, dict, str]], quantity: str, unit: str) -> None:
    """``curves`` [(t, y, style, label)] on one panel, each readable: none drawn but a note when all are
    zero throughout; a curve whose peak is more than :data:`SCALE_RATIO` times below the largest on
    a scale of its own on the right (a bounded force beside a pulse)."""
    ax.grid(True)
    ax.set(ylabel=f"{quantity} [{unit}]")
    peaks = [float(np.abs(y).max()) if len(y) else 0.0 for _, y, _, _ in curves]
    if not any(peaks):
        note(ax, f"{quantity} = 0 {unit} throughout" + (" (every run)" if len(curves) > 1 else ""))
        ax.set_ylim(-1.0, 1.0)
        ax.set_yticks([0.0])
        return
    small = [0.0 < peak < max(peaks) / SCALE_RATIO for peak in peaks]
    right = ax.twinx() if any(small) else None
    for (t, y, style, label), own_scale in zip(curves, small):
        if own_scale:
            right.plot(t, y, **style, label=label + RIGHT_SCALE)
        else:
            ax.plot(t, y, **style, label=label)
    if right is not None:
        names = ", ".join(label for (_, _, _, label), own in zip(curves, small) if own)
        right.set_ylabel(f"{quantity} [{unit}], right: {names}", fontsize=8)


def disturbance_figure(
    runs: Mapping[str, Results], title: str, estimates: Mapping[str, np.ndarray] | None = None
) -> Figure:
    """The force per axis (Figs. 2, 6, 9, 11, 13): the applied Disturbance.F of every scheme where the
    schemes differ and, given ``estimates`` {scheme: F_hat (steps, 3)}, the external-force estimate
    the controller would show (:mod:`co_sim.simulation.force_estimate`); the applied force is left out where it
    is zero throughout (the payload of Fig. 9 is in the arm's model, not in Disturbance.F)."""
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 6.8), sharex=True, layout="constrained")
    groups = _distinct(runs, "Disturbance.F")
    applied_zero = all(not np.any(r["Disturbance.F"]) for r in runs.values())
    show_applied = not (estimates and applied_zero)
    for i, ax in enumerate(axes):
        curves = []
        for name, f in (estimates or {}).items():
            curves.append((runs[name].time, f[:, i], _style(len(curves), name), f"F_hat: {name}"))
        if show_applied:
            for names, r in groups:
                style = _style(len(curves), names[0])
                if estimates:
                    style.update(lw=1.0, ls=(0, (3, 2)), zorder=10)
                curves.append((r.time, r["Disturbance.F"][:, i], style, f"applied: {', '.join(names)}"))
        _draw_panel(ax, curves, f"F_{AXES[i]}", "N")
    axes[-1].set(xlabel="t [s]")
    _legend_above(axes[0], 2 if estimates else 3, panels=fig.axes)
    if not estimates:
        what = "Applied disturbance force Disturbance.F (what the controller sees: Lambda_p = I, exact model)"
    elif applied_zero:
        what = "Estimated external force F_hat (momentum observer, controller's nominal model); Disturbance.F = 0"
    else:
        what = "External force: estimate F_hat (solid; momentum observer, nominal model), applied (dotted)"
    fig.suptitle(f"{what}\n{title}", fontsize=10)
    return fig


def position_figure(runs: Mapping[str, Results], title: str) -> Figure:
    """Position p against the desired y_d per axis, each scheme (Figs. 3, 12, 14)."""
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 6.8), sharex=True, layout="constrained")
    desired = _distinct(runs, "Controller.y_d")
    for i, ax in enumerate(axes):
        for j, (name, r) in enumerate(runs.items()):
            ax.plot(r.time, r["Arm.p"][:, i], **_style(j, name), label=f"p ({name})")
        for j, (names, r) in enumerate(desired):
            style = {**DESIRED, "color": "k" if j == 0 else "0.45"}
            ax.plot(r.time, r["Controller.y_d"][:, i], **style, label=f"y_d desired ({', '.join(names)})")
        ax.set(ylabel=f"{AXES[i]} [m]")
        ax.grid(True)
    _legend_above(axes[0], len(runs) + len(desired))
    axes[-1].set(xlabel="t [s]")
    fig.suptitle(f"Position against desired\n{title}", fontsize=10)
    return fig


def zoom_start(r: Results) -> float:
    """Start of the tracking-error zoom: the first sample after which |e_t| stays below ZOOM_BELOW of
    its maximum, rounded up to 0.5 s (the transient and any pushed interval then lie before it)."""
    e = tracking_error(r)
    above = np.flatnonzero(e > ZOOM_BELOW * e.max())
    t = r.time[above[-1]] if len(above) else r.time[0]
    return float(min(np.ceil(2.0 * t) / 2.0, r.time[-2]))


def _inset_place(ax, lines) -> tuple[float, float, float, float]:
    """Of INSET_PLACES, the one over the fewest data points of ``lines`` (axes fractions)."""
    to_axes = ax.transData + ax.transAxes.inverted()
    points = np.vstack([to_axes.transform(np.column_stack(line.get_data())) for line in lines])

    def covered(place):
        x0, y0, w, h = place
        x, y = points[:, 0], points[:, 1]
        return int(np.count_nonzero((x >= x0) & (x <= x0 + w) & (y >= y0) & (y <= y0 + h)))

    return min(INSET_PLACES, key=covered)


def tracking_figure(runs: Mapping[str, Results], title: str, inset_from: float | None = None) -> Figure:
    """The tracking-error norm |p - y_d|, each scheme (Figs. 4, 7, 10, 15), with an inset zooming on
    the proposed scheme's error from ``inset_from`` (default :func:`zoom_start`) to the end: x- and
    y-limits from that window's data, the window marked on the main axes."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.0), layout="constrained")
    fig.suptitle(f"Tracking error\n{title}", fontsize=10)
    if "proposed" not in runs:  # no zoom: a small error beside a large one gets a scale of its own
        curves = [(r.time, 1e3 * tracking_error(r), _style(j, n), n) for j, (n, r) in enumerate(runs.items())]
        _draw_panel(ax, curves, "|e_t| = |p - y_d|", "mm")
        ax.set(xlabel="t [s]")
        _legend_above(ax, len(runs), panels=fig.axes)
        return fig
    lines = []
    for j, (name, r) in enumerate(runs.items()):
        lines += ax.plot(r.time, 1e3 * tracking_error(r), **_style(j, name), label=name)
    ax.set(xlabel="t [s]", ylabel="|e_t| = |p - y_d| [mm]")
    ax.grid(True)
    _legend_above(ax, len(runs))
    if "proposed" in runs:
        r = runs["proposed"]
        start = zoom_start(r) if inset_from is None else inset_from
        keep = r.time >= start
        t, e = r.time[keep], 1e3 * tracking_error(r)[keep]
        margin = 0.08 * (e.max() - e.min()) or 0.08 * max(abs(e.max()), 1e-9)
        fig.canvas.draw()  # final main-axes limits before the inset is placed
        inset = ax.inset_axes(_inset_place(ax, lines))
        inset.plot(t, e, **{**_style(0, "proposed"), "lw": 1.4})
        inset.set_xlim(t[0], t[-1])
        inset.set_ylim(e.min() - margin, e.max() + margin)
        inset.set_title(f"zoom: proposed, t ≥ {start:g} s [mm]", fontsize=8)
        inset.tick_params(labelsize=7)
        inset.grid(True)
        ax.indicate_inset_zoom(inset, edgecolor="0.3")
    return fig


def decomposition_figure(r: Results, title: str) -> Figure:
    """e = p - y, e_r = y - y_d and e_t = p - y_d per axis: e_r compensates e (Fig. 5)."""
    plt = _plt()
    p, y, yd = r["Arm.p"], r["Controller.y"], r["Controller.y_d"]
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 6.8), sharex=True, layout="constrained")
    for i, ax in enumerate(axes):
        ax.plot(r.time, 1e3 * (p - y)[:, i], color="C0", lw=2.2, label="e = p - y")
        ax.plot(r.time, 1e3 * (y - yd)[:, i], color="C1", lw=1.4, ls=DASHES[1], label="e_r = y - y_d")
        ax.plot(r.time, 1e3 * (p - yd)[:, i], color="k", lw=1.0, zorder=10, label="e_t = p - y_d")
        ax.set(ylabel=f"{AXES[i]} [mm]")
        ax.grid(True)
    _legend_above(axes[0], 3)
    axes[-1].set(xlabel="t [s]")
    fig.suptitle(f"Error decomposition (proposed)\n{title}", fontsize=10)
    return fig


def contact_response_figure(runs: Mapping[str, Results], axis: int, title: str) -> Figure:
    """p and the virtual reference y along one axis, with and without the contact (Fig. 8); the run
    without contact wide and pale underneath, so both show where they coincide."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.0), layout="constrained")
    for name, label, look, p_dashes, y_dashes in (
        ("undisturbed", "without contact", {"lw": 3.0, "alpha": 0.5}, (0, (6, 3)), (0, (1.0, 2.0))),
        ("proposed", "with contact", {"lw": 1.3}, "-", "-."),
    ):
        if name in runs:  # p and y of one run coincide where it tracks: a dash pattern each tells them apart
            r = runs[name]
            ax.plot(r.time, r["Arm.p"][:, axis], color="C0", ls=p_dashes, **look, label=f"p ({label})")
            ax.plot(r.time, r["Controller.y"][:, axis], color="C1", ls=y_dashes, **look, label=f"y ({label})")
    r = next(iter(runs.values()))
    ax.plot(r.time, r["Controller.y_d"][:, axis], **DESIRED, label="y_d")
    ax.set(xlabel="t [s]", ylabel=f"{AXES[axis]} [m]")
    ax.grid(True)
    _legend_above(ax, 3)
    fig.suptitle(f"Response with and without contact\n{title}", fontsize=10)
    return fig


def stop_term(r: Results, controller: Mapping[str, object]) -> np.ndarray:
    """tau_a / tau - 1 = exp(stop_exponent(l, a_sig, c_sig)) of eq. (8) on the length the phase stops
    on, l = max(|e|, w_o |e_o|) (``fmu_sources.compiled.phase_stop``; w_o |e_o| only under
    ``orientation = dmp``), from the run's e and e_o: exact where tau_a itself rounds to tau (a
    difference below one ulp of tau_a). Kept within [1e-300, 1e300] for the log axis (a phase stop
    switched off, c_sig huge, underflows to 0)."""
    a_sig, c_sig = float(controller["a_sig"]), float(controller["c_sig"])
    error = np.linalg.norm(r["Controller.e"], axis=1)
    w_o = float(controller.get("orientation_error_scale", 0.0)) if controller.get("orientation") == "dmp" else 0.0
    orientation = w_o * np.linalg.norm(r["Controller.e_o"], axis=1) if w_o else np.zeros_like(error)
    exponent = np.array(
        [stop_exponent(stop_length(float(e), float(o)), a_sig, c_sig) for e, o in zip(error, orientation)]
    )
    return np.exp(np.clip(exponent, np.log(1e-300), np.log(1e300)))


#: below this largest tau_a / tau - 1 the phase panel notes that the phase stop never acted
PHASE_STOP_VISIBLE = 1e-3


def phase_figure(runs: Mapping[str, Results], title: str, controllers: Mapping[str, Mapping[str, object]]) -> Figure:
    """The phase s and the phase stop tau_a / tau - 1 = exp(a_sig (|e| - c_sig)) (eq. 8) on a log axis,
    each scheme; ``controllers`` gives each scheme's a_sig and c_sig. Above 1 (|e| > c_sig) tau_a
    exceeds 2 tau: the phase practically stops."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 5.6), sharex=True, layout="constrained")
    terms = {name: stop_term(r, controllers[name]) for name, r in runs.items()}
    for j, (name, r) in enumerate(runs.items()):
        a1.plot(r.time, r["Controller.s"], **_style(j, name), label=name)
    a1.set(ylabel="phase s")
    a2.set(xlabel="t [s]", ylabel="tau_a / tau - 1\n= exp(a_sig (|e| - c_sig))")
    for ax in (a1, a2):
        ax.grid(True)
    _legend_above(a1, len(runs))
    largest = max(float(term.max()) for term in terms.values())
    if largest < PHASE_STOP_VISIBLE:  # tau_a = tau to the eye: a flat line at exp(-a_sig c_sig) says nothing
        errors = max(float(np.linalg.norm(r["Controller.e"], axis=1).max()) for r in runs.values())
        c_sig = min(float(c["c_sig"]) for c in controllers.values())
        note(a2, f"tau_a / tau - 1 stays below {largest:.0e} in every run: the phase stop never slowed the\n"
                 f"phase (|e| at most {1e3 * errors:.2f} mm, c_sig = {1e3 * c_sig:.0f} mm)")  # fmt: skip
        a2.set_yticks([])
    else:
        lo, hi = 1.0, 1.0
        for j, (name, r) in enumerate(runs.items()):
            a2.semilogy(r.time, terms[name], **_style(j, name), label=name)
            lo, hi = min(lo, float(terms[name].min())), max(hi, float(terms[name].max()))
        stop = a2.axhline(1.0, color="0.3", lw=1.0, ls=":", label="|e| = c_sig: tau_a = 2 tau")
        a2.set_ylim(max(lo / 10.0, 1e-300), min(hi * 10.0, 1e300))
        a2.legend(handles=[stop], fontsize=8, loc="best")
    fig.suptitle(f"Phase and phase stopping (eq. 8)\n{title}", fontsize=10)
    return fig


def goal_figure(runs: Mapping[str, Results], title: str, goals: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> Figure:
    """A goal moved during the motion: per axis, each scheme's position p and desired y_d with the
    goal its Controller moves to, ``goals`` {scheme: (times, goals)} (a step at each change of a goal
    source connected to Controller.g or of an event,
    :func:`co_sim.simulation.metrics.goal_schedule`); the goal changes marked by vertical lines."""
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 6.8), sharex=True, layout="constrained")
    changes = sorted({float(t) for times, _ in goals.values() for t in times[1:]})
    for i, ax in enumerate(axes):
        for j, (name, r) in enumerate(runs.items()):
            style = _style(j, name)
            ax.plot(r.time, r["Arm.p"][:, i], **style, label=f"p ({name})")
            ax.plot(r.time, r["Controller.y_d"][:, i], **{**DESIRED, "color": style["color"]}, label=f"y_d ({name})")
            times, values = goals[name]
            t = np.append(times, r.time[-1])
            g = np.vstack([values, values[-1:]])
            ax.step(t, g[:, i], where="post", color=style["color"], lw=0.9, ls=":", label=f"goal ({name})")
        for t in changes:
            ax.axvline(t, color="0.4", lw=0.8, ls="--")
        ax.set(ylabel=f"{AXES[i]} [m]")
        ax.grid(True)
    _legend_above(axes[0], 3)
    axes[-1].set(xlabel="t [s]")
    moved = ", ".join(f"{t:g} s" for t in changes) or "never"
    fig.suptitle(f"Position, desired y_d and the goal (goal moved at {moved})\n{title}", fontsize=10)
    return fig


def force_estimates(
    runs: Mapping[str, Results], robot: str, controllers: Mapping[str, Mapping[str, object]]
) -> dict[str, np.ndarray]:
    """F_hat of every scheme whose controller leaves dynamics uncompensated (the Jacobian-transpose
    law of Sec. V): there the controller sees more than Disturbance.F. Under the inverse-dynamics
    law on the exact model (cartesian3, Sec. IV) the applied force is what it sees: none."""
    return {
        name: estimated_force(r, robot, nominal_payload_mass=float(controllers[name].get("nominal_payload_mass", 0.0)))
        for name, r in runs.items()
        if controllers[name].get("law") == "jacobian_transpose"
    }


def orientation_figure(
    runs: Mapping[str, Results], title: str, robot: str, controllers: Mapping[str, Mapping[str, object]]
) -> Figure:
    """The pose DMP's orientation: the hand's angle to the goal g_o q_0 (forward kinematics of Arm.q,
    :mod:`co_sim.simulation.orientation`), the error |e_o| to the virtual (coupled) or desired
    orientation q_r, and the applied moment |Disturbance.M| where there is one."""
    plt = _plt()
    moment = any("Disturbance.M" in r and np.any(r["Disturbance.M"]) for r in runs.values())
    rows = 3 if moment else 2
    fig, axes = plt.subplots(rows, 1, figsize=(7.5, 2.3 * rows + 0.4), sharex=True, layout="constrained")
    for i, (name, r) in enumerate(runs.items()):
        style = _style(i, name)
        axes[0].plot(r.time, orientation_error_to_goal(r, robot, controllers[name]), **style, label=name)
        axes[1].plot(r.time, np.linalg.norm(r["Controller.e_o"], axis=1), **style, label=name)
        if moment:
            axes[2].plot(r.time, np.linalg.norm(r["Disturbance.M"], axis=1), **style, label=name)
    axes[0].set(ylabel="hand to goal [rad]")
    axes[1].set(ylabel="|e_o| [rad]")
    if moment:
        axes[2].set(ylabel="|M| [N.m]")
    for ax in axes:
        ax.grid(True)
    axes[-1].set(xlabel="t [s]")
    _legend_above(axes[0], len(runs))
    fig.suptitle(f"Orientation: hand to goal (FK of Arm.q) and e_o = 2 log(q q_r^-1)\n{title}", fontsize=10)
    return fig


def scenario_figures(
    name: str,
    title: str,
    runs: dict[str, Results],
    out_dir: Path,
    contact_axis: int | None = None,
    *,
    robot: str,
    controllers: Mapping[str, Mapping[str, object]],
    goals: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> list[Path]:
    """Every figure of one scenario into ``out_dir``; ``controllers`` holds each scheme's complete
    Controller parameters (defaults included), ``robot`` the catalogue name of its arm; ``goals``
    {scheme: (times, goals)}, when some scheme's goal moves, adds the goal figure (:func:`goal_figure`)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    main = {k: v for k, v in runs.items() if k != "undisturbed"}
    missing = sorted(set(runs) - set(controllers))
    if missing:
        raise ValueError(f"no Controller parameters for scheme(s) {', '.join(missing)}")
    figs = {}
    if all("Disturbance.F" in r for r in main.values()):  # a system without a Disturbance has no force to show
        figs["disturbance"] = disturbance_figure(main, title, force_estimates(main, robot, controllers))
    figs |= {
        "position": position_figure(main, title),
        "tracking-error": tracking_figure(main, title),
        "phase": phase_figure(main, title, controllers),
    }
    if "proposed" in runs:
        figs["error-decomposition"] = decomposition_figure(runs["proposed"], title)
    if any(controllers[name].get("orientation") == "dmp" for name in main):
        figs["orientation"] = orientation_figure(main, title, robot, controllers)
    if contact_axis is not None and "undisturbed" in runs:
        figs["contact-response"] = contact_response_figure(runs, contact_axis, title)
    if goals and any(len(times) > 1 for times, _ in goals.values()):
        figs["goal"] = goal_figure(main, title, goals)
    return [_save(fig, out_dir / f"{name}-{kind}.png") for kind, fig in figs.items()]
