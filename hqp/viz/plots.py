"""A run's figures from its log, and overlays of two runs (``hqp compare``).

``rcm_distance.png`` (the paper's Fig. 5), ``tooltip.png`` (Fig. 6), ``joints.png`` (Fig. 7),
``tip_error.png`` (the tool tip's error norm), ``torques.png`` (the commanded torque against
the joints' limits) and, with inequality tasks, ``fixtures.png``. The paper's figure numbers
appear in the titles of the paper's scenario only (``configs/paper.yaml``, named ``paper``).
Every line of a run is labelled with its solver (``solver_label``); an overlaid run is dashed.
Legends sit outside the axes, to the right, so that they hide no data.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

from hqp.core.files import write_atomically

#: the scenario whose figures are the paper's (Figs. 5-7): configs/paper.yaml's name
PAPER_SCENARIO = "paper"
#: how a figure names a solver of ``hqp.solvers.registry.SOLVERS``
SOLVER_LABELS = {
    "projector": "projector (null-space projectors)",
    "cascade_qp": "QP cascade (cascade_qp)",
}
STYLES = ("-", "--", ":")
DPI = 120


def solver_label(name: str) -> str:
    """A solver's name as the figures write it (its registry name if it has no label)."""
    return SOLVER_LABELS.get(name, name)


def _shade(ax, windows) -> None:
    for i, (t0, t1) in enumerate(windows):
        ax.axvspan(t0, t1, color="0.85", zorder=0, label="collision" if i == 0 else None)


def _legend_outside(ax, **kwargs) -> None:
    """The axes' legend to their right, outside the data."""
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
              **kwargs)  # fmt: skip


def _title(runs, what: str, figure: int | None = None) -> str:
    """``<scenario>: <what>``, with the paper's figure number on the paper's scenario, and the
    solver's name where the figure shows one run (else the legend names each)."""
    result = runs[0]
    number = f" (Fig. {figure})" if figure is not None and result.scenario == PAPER_SCENARIO else ""
    solver = f" [{result.solver}]" if len(runs) == 1 else ""
    return f"{result.scenario}{solver}: {what}{number}"


def _save(fig, path: Path) -> None:
    """``fig`` as the PNG ``path``, whole or absent (``hqp.core.files``), and closed."""
    try:
        write_atomically(path, lambda tmp: fig.savefig(tmp, dpi=DPI))
    finally:
        plt.close(fig)


def paper_figures(result, out: Path, others=()) -> list[str]:
    """A run's figures in ``out`` (module docstring); the names written.

    ``others`` are further runs to overlay (dashed), e.g. the other solver of ``hqp compare``.
    """
    runs = [result, *others]
    windows = result.summary.get("collision_windows_s", [])
    rcm_figure(runs, windows, out / "rcm_distance.png")
    tooltip_figure(runs, windows, out / "tooltip.png")
    written = ["rcm_distance.png", "tooltip.png"]
    if result.fixtures:
        fixture_figure(runs, windows, out / "fixtures.png")
    joints_figure(runs, windows, out / "joints.png")
    written.append("joints.png")
    if tip_error_figure(runs, windows, out / "tip_error.png"):
        written.append("tip_error.png")
    torque_figure(runs, windows, out / "torques.png")
    written.append("torques.png")
    return written + (["fixtures.png"] if result.fixtures else [])


def tooltip_figure(runs, windows, path: Path) -> None:
    """The tool tip's x, y, z and their reference against time (Fig. 6)."""
    result = runs[0]
    fig, axes = plt.subplots(3, 1, figsize=(8.5, 6), sharex=True, layout="constrained")
    for i, (ax, name) in enumerate(zip(axes, "xyz", strict=True)):
        _shade(ax, windows)
        ax.plot(result.log["t"], result.log["tooltip_ref"][:, i], color="k", lw=1, ls="--",
                label="reference")  # fmt: skip
        for run, style in zip(runs, STYLES, strict=False):
            ax.plot(run.log["t"], run.log["tooltip"][:, i], style,
                    label=f"tool tip, {solver_label(run.solver)}")  # fmt: skip
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
    axes[0].set_title(_title(runs, "tool-tip position", 6))
    _legend_outside(axes[0])
    axes[-1].set_xlabel("time [s]")
    _save(fig, path)


def joints_figure(runs, windows, path: Path) -> None:
    """The joint positions against time (Fig. 7): a colour per joint, a line style per run."""
    result = runs[0]
    fig, ax = plt.subplots(figsize=(8.5, 4.5), layout="constrained")
    _shade(ax, windows)
    q = np.rad2deg(result.log["q"])
    handles: list = []
    for j in range(q.shape[1]):
        label = result.joint_names[j] if j < len(result.joint_names) else f"joint {j + 1}"
        (line,) = ax.plot(result.log["t"], q[:, j], color=f"C{j}", label=label)
        handles.append(line)
        for run, style in zip(runs[1:], STYLES[1:], strict=False):
            ax.plot(run.log["t"], np.rad2deg(run.log["q"][:, j]), style, color=f"C{j}")
    if len(runs) > 1:  # which line style is which solver
        handles += [
            Line2D([], [], color="k", ls=style, label=solver_label(run.solver))
            for run, style in zip(runs, STYLES, strict=False)
        ]
    handles += [h for h in ax.get_legend_handles_labels()[0] if h.get_label() == "collision"]
    ax.set(xlabel="time [s]", ylabel="joint position [deg]",
           title=_title(runs, "joint positions", 7))  # fmt: skip
    _legend_outside(ax, handles=handles)
    ax.grid(alpha=0.3)
    _save(fig, path)


def tip_error_figure(runs, windows, path: Path) -> bool:
    """‖x_d − x‖ of the tool tip against time, in mm; False (nothing written) without a
    tool-tip reference in the stack."""
    if not any(np.any(np.isfinite(run.log["tooltip_ref"])) for run in runs):
        return False
    fig, ax = plt.subplots(figsize=(8.5, 3.5), layout="constrained")
    _shade(ax, windows)
    for run, style in zip(runs, STYLES, strict=False):
        error = np.linalg.norm(run.log["tooltip_ref"] - run.log["tooltip"], axis=1)
        ax.plot(run.log["t"], 1e3 * error, style, label=f"|x_d - x|, {solver_label(run.solver)}")
    ax.set(xlabel="time [s]", ylabel="tool-tip error [mm]",
           title=_title(runs, "tool-tip error norm"))  # fmt: skip
    ax.set_ylim(bottom=0)
    _legend_outside(ax)
    ax.grid(alpha=0.3)
    _save(fig, path)
    return True


def torque_figure(runs, windows, path: Path) -> None:
    """Each joint's commanded torque τ_c against time, with its limits (±, dashed red)."""
    result = runs[0]
    tau = result.log["tau_c"]
    n = tau.shape[1] if tau.ndim == 2 else 0
    fig, axes = plt.subplots(max(n, 1), 1, figsize=(8.5, 1.15 * max(n, 1) + 1.2), sharex=True,
                             squeeze=False, layout="constrained")  # fmt: skip
    limits = result.torque_limits
    for j, ax in enumerate(axes[:, 0][:n]):
        _shade(ax, windows)
        for run, style in zip(runs, STYLES, strict=False):
            ax.plot(run.log["t"], run.log["tau_c"][:, j], style, color=f"C{j}", lw=1,
                    label=f"τ_c, {solver_label(run.solver)}")  # fmt: skip
        if limits is not None:
            lower, upper = limits
            ax.axhline(upper[j], color="tab:red", lw=0.8, ls="--", label="limit")
            ax.axhline(lower[j], color="tab:red", lw=0.8, ls="--")
            span = upper[j] - lower[j]
            ax.set_ylim(lower[j] - 0.08 * span, upper[j] + 0.08 * span)
        name = result.joint_names[j] if j < len(result.joint_names) else f"joint {j + 1}"
        ax.set_ylabel(f"{name} [N m]{_peak_share(runs, j, limits)}", fontsize=8)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].set_title(_title(runs, "commanded joint torque against the limits"))
    handles = [
        Line2D([], [], color="0.3", ls=style, label=f"τ_c, {solver_label(run.solver)}")
        for run, style in zip(runs, STYLES, strict=False)
    ]
    if limits is not None:
        handles.append(Line2D([], [], color="tab:red", lw=0.8, ls="--", label="limit (±)"))
    handles += [
        h for h in axes[0, 0].get_legend_handles_labels()[0] if h.get_label() == "collision"
    ]
    _legend_outside(axes[0, 0], handles=handles)
    axes[-1, 0].set_xlabel("time [s]")
    _save(fig, path)


def _peak_share(runs, j: int, limits) -> str:
    """``\npeak 42 %``: the largest |τ_c| of joint j over the runs, as a share of its limit."""
    if limits is None:
        return ""
    bound = max(abs(float(limits[0][j])), abs(float(limits[1][j])))
    peak = max(float(np.max(np.abs(run.log["tau_c"][:, j]), initial=0.0)) for run in runs)
    return f"\npeak {100 * peak / bound:.0f} %" if bound > 0 else ""


def fixture_figure(runs, windows, path: Path, styles=STYLES) -> None:
    """Each inequality task's rows h (≥ 0 to keep) against time, in mm, one line per run."""
    names = runs[0].fixtures
    fig, axes = plt.subplots(len(names), 1, figsize=(8.5, 2.6 * len(names)), squeeze=False,
                             layout="constrained")  # fmt: skip
    for ax, name in zip(axes[:, 0], names, strict=True):
        _shade(ax, windows)
        for run, style in zip(runs, styles, strict=False):
            h = 1e3 * run.log[f"value_{name}"]
            ax.plot(run.log["t"], h, style, label=f"{name}, {solver_label(run.solver)}")
        ax.axhline(0.0, color="tab:red", lw=0.8, label="boundary (h = 0)")
        ax.set_ylabel(f"{name}: h [mm]")
        ax.grid(alpha=0.3)
        _legend_outside(ax)
    axes[0, 0].set_title(_title(runs, "virtual fixtures (h ≥ 0 is allowed)"))
    axes[-1, 0].set_xlabel("time [s]")
    _save(fig, path)


def rcm_figure(runs, windows, path: Path, styles=STYLES) -> None:
    """D(t) of each run, with the paper's 0.5 mm bound, kept in view (Fig. 5)."""
    fig, ax = plt.subplots(figsize=(8.5, 3.5), layout="constrained")
    _shade(ax, windows)
    peak = 0.0
    for run, style in zip(runs, styles, strict=False):
        D = 1e3 * run.log["rcm_distance"]
        ax.plot(run.log["t"], D, style, label=f"D, {solver_label(run.solver)}")
        if np.any(np.isfinite(D)):
            peak = max(peak, float(np.nanmax(D)))
    ax.axhline(0.5, color="tab:red", lw=0.8, ls=":", label="0.5 mm (paper's bound)")
    ax.set(xlabel="time [s]", ylabel="RCM distance D [mm]", title=_title(runs, "RCM distance", 5))
    ax.set_ylim(0.0, 1.1 * max(peak, 0.5))
    _legend_outside(ax)
    ax.grid(alpha=0.3)
    _save(fig, path)
