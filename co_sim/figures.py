"""Figures like the paper's (matplotlib, PNG), from the results of a scenario's schemes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from co_sim.metrics import tracking_error
from co_sim.results import Results

AXES = ("x", "y", "z")
COLORS = {"proposed": "C0", "conventional": "C3", "undisturbed": "C2", "bounded": "C4", "collision": "C1"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def disturbance(runs: dict[str, Results], title: str, path: Path) -> Path:
    """The disturbance input per axis (Figs. 2, 6, 9, 11, 13)."""
    plt = _plt()
    r = next(iter(runs.values()))
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for i, a in enumerate(AXES):
        ax.plot(r.time, r["Disturbance.F"][:, i], label=f"F_{a}")
    ax.set(xlabel="t [s]", ylabel="F [N]", title=f"Disturbance input: {title}")
    ax.grid(True)
    ax.legend()
    return _save(fig, path)


def position(runs: dict[str, Results], title: str, path: Path) -> Path:
    """Position p against the desired y_d per axis, each scheme (Figs. 3, 12, 14)."""
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    for name, r in runs.items():
        for i, ax in enumerate(axes):
            ax.plot(r.time, r["Arm.p"][:, i], color=COLORS.get(name), label=f"p ({name})")
    r = next(iter(runs.values()))
    for i, ax in enumerate(axes):
        ax.plot(r.time, r["Controller.y_d"][:, i], "k--", lw=1, label="y_d desired")
        ax.set(ylabel=f"{AXES[i]} [m]")
        ax.grid(True)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"Position against desired: {title}")
    axes[-1].set(xlabel="t [s]")
    return _save(fig, path)


def tracking(runs: dict[str, Results], title: str, path: Path, inset_from: float | None = None) -> Path:
    """The tracking-error norm |p - y_d|, each scheme, with a zoomed inset (Figs. 4, 7, 10, 15)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for name, r in runs.items():
        ax.plot(r.time, 1e3 * tracking_error(r), color=COLORS.get(name), label=name)
    ax.set(xlabel="t [s]", ylabel="|e_t| = |p - y_d| [mm]", title=f"Tracking error: {title}")
    ax.grid(True)
    ax.legend(loc="upper left")
    if "proposed" in runs and inset_from is not None:
        r = runs["proposed"]
        keep = r.time >= inset_from
        inset = ax.inset_axes([0.55, 0.45, 0.42, 0.45])
        inset.plot(r.time[keep], 1e3 * tracking_error(r)[keep], color=COLORS["proposed"])
        inset.set_title(f"proposed, t > {inset_from:g} s", fontsize=8)
        inset.tick_params(labelsize=7)
        inset.grid(True)
    return _save(fig, path)


def decomposition(r: Results, title: str, path: Path) -> Path:
    """e = p - y, e_r = y - y_d and e_t = p - y_d per axis: e_r compensates e (Fig. 5)."""
    plt = _plt()
    p, y, yd = r["Arm.p"], r["Controller.y"], r["Controller.y_d"]
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(r.time, 1e3 * (p - y)[:, i], label="e = p - y")
        ax.plot(r.time, 1e3 * (y - yd)[:, i], label="e_r = y - y_d")
        ax.plot(r.time, 1e3 * (p - yd)[:, i], "k", lw=1, label="e_t = p - y_d")
        ax.set(ylabel=f"{AXES[i]} [mm]")
        ax.grid(True)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"Error decomposition (proposed): {title}")
    axes[-1].set(xlabel="t [s]")
    return _save(fig, path)


def contact_response(runs: dict[str, Results], axis: int, title: str, path: Path) -> Path:
    """p and the virtual reference y along one axis, with and without the contact (Fig. 8)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for name, style in (("proposed", "-"), ("undisturbed", "--")):
        if name in runs:
            r = runs[name]
            label = "with contact" if name == "proposed" else "without contact"
            ax.plot(r.time, r["Arm.p"][:, axis], style, color="C0", label=f"p ({label})")
            ax.plot(r.time, r["Controller.y"][:, axis], style, color="C1", label=f"y ({label})")
    r = next(iter(runs.values()))
    ax.plot(r.time, r["Controller.y_d"][:, axis], "k:", lw=1, label="y_d")
    ax.set(xlabel="t [s]", ylabel=f"{AXES[axis]} [m]", title=f"Response with and without contact: {title}")
    ax.grid(True)
    ax.legend(fontsize=8)
    return _save(fig, path)


def phase(runs: dict[str, Results], title: str, path: Path) -> Path:
    """The phase s and the adaptive time scaling tau_a (eq. 8), each scheme."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for name, r in runs.items():
        a1.plot(r.time, r["Controller.s"], color=COLORS.get(name), label=name)
        a2.semilogy(r.time, np.maximum(r["Controller.tau_a"], 1e-3), color=COLORS.get(name), label=name)
    a1.set(ylabel="phase s", title=f"Phase and phase stopping: {title}")
    a2.set(xlabel="t [s]", ylabel="tau_a [s]")
    for ax in (a1, a2):
        ax.grid(True)
        ax.legend(fontsize=8)
    return _save(fig, path)


def scenario_figures(name: str, title: str, runs: dict[str, Results], out_dir: Path, contact_axis=None) -> list[Path]:
    """Every figure of one scenario into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    main = {k: v for k, v in runs.items() if k != "undisturbed"}
    paths = [
        disturbance(main, title, out_dir / f"{name}-disturbance.png"),
        position(main, title, out_dir / f"{name}-position.png"),
        tracking(main, title, out_dir / f"{name}-tracking-error.png", inset_from=2.0),
        phase(main, title, out_dir / f"{name}-phase.png"),
    ]
    if "proposed" in runs:
        paths.append(decomposition(runs["proposed"], title, out_dir / f"{name}-error-decomposition.png"))
    if contact_axis is not None and "undisturbed" in runs:
        paths.append(contact_response(runs, contact_axis, title, out_dir / f"{name}-contact-response.png"))
    return paths
