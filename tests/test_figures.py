"""The figures explain themselves: solver names in the legends, legends beside the data, the
paper's figure numbers on the paper's scenario only, the torque and tool-tip error plots, and a
sweep plot whose parts are labelled. Synthetic logs (no simulation) except one short run."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest
from conftest import CONFIGS, without_events

from hqp.apps.cli import main as cli_main
from hqp.apps.sweep import SweepResult, summarize_sweep, sweep_figure
from hqp.sim.run import RunResult
from hqp.viz import plots

JOINTS = [f"A{j + 1}" for j in range(7)]
LIMITS = (
    -np.array([176, 176, 110, 110, 110, 40, 40.0]),
    np.array([176, 176, 110, 110, 110, 40, 40.0]),
)


def fake_run(scenario: str, solver: str, fixtures: tuple[str, ...] = (), D_scale=1e-4):
    """A RunResult with a smooth log of 300 ticks (what the figures read)."""
    t = np.linspace(0.0, 3.0, 300)
    wave = np.sin(t)[:, None]
    ref = np.column_stack([np.zeros_like(t), 0.5 + 0.01 * t, 0.1 - 0.01 * t])
    log = {
        "t": t,
        "tooltip_ref": ref,
        "tooltip": ref + 1e-3 * wave,
        "rcm_distance": D_scale * (1 + np.sin(3 * t)),
        "q": 0.3 * wave * np.arange(1, 8),
        "tau_c": 5.0 * wave * np.arange(1, 8),
    }
    for name in fixtures:
        log[f"value_{name}"] = (2e-3 * np.cos(t))[:, None]
    summary = {"collision_windows_s": [[1.0, 2.0]]}
    return RunResult(
        scenario, solver, log, summary, "completed", ["tool_tip"], list(fixtures), JOINTS, LIMITS
    )


@pytest.fixture
def figures(monkeypatch, tmp_path):
    """Draw ``paper_figures`` into tmp_path and keep each Figure open, by file name."""
    kept: dict = {}
    save = plots._save

    def keep(fig, path):
        fig.savefig(path, dpi=40)
        kept[path.name] = fig

    monkeypatch.setattr(plots, "_save", keep)

    def draw(result, others=()):
        kept.clear()
        written = plots.paper_figures(result, tmp_path, others=others)
        return written, dict(kept)

    yield draw
    monkeypatch.setattr(plots, "_save", save)
    plt.close("all")


def legend_texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().texts]


def test_compare_figures_name_each_solver_in_their_legends(figures):
    a, b = (
        fake_run("lateral", "projector", ("tissue",)),
        fake_run("lateral", "cascade_qp", ("tissue",)),
    )
    written, figs = figures(a, others=[b])
    assert set(written) == {
        "rcm_distance.png", "tooltip.png", "joints.png", "tip_error.png", "torques.png",
        "fixtures.png",
    }  # fmt: skip
    for name, fig in figs.items():
        texts = " | ".join(legend_texts(fig))
        assert "projector (null-space projectors)" in texts, name
        assert "QP cascade (cascade_qp)" in texts, name


def test_legends_sit_outside_every_axes(figures):
    _, figs = figures(
        fake_run("lateral", "projector", ("tissue",)),
        [fake_run("lateral", "cascade_qp", ("tissue",))],
    )
    for name, fig in figs.items():
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        boxes = [ax.get_window_extent(renderer) for ax in fig.axes]
        for ax in fig.axes:
            legend = ax.get_legend()
            if legend is None:
                continue
            box = legend.get_window_extent(renderer)
            for axes_box in boxes:  # over no axes, the joints' A4 curve included
                assert box.x0 >= axes_box.x1 - 1 or not box.overlaps(axes_box), name


def test_the_paper_figure_numbers_are_on_the_papers_scenario_only(figures):
    _, paper = figures(fake_run("paper", "projector"))
    titles = {name: fig.axes[0].get_title() for name, fig in paper.items()}
    assert "(Fig. 5)" in titles["rcm_distance.png"]
    assert "(Fig. 6)" in titles["tooltip.png"]
    assert "(Fig. 7)" in titles["joints.png"]
    assert "[projector]" in titles["joints.png"]  # one run: its solver in the title
    _, lateral = figures(fake_run("lateral", "projector"))
    assert not any("Fig." in fig.axes[0].get_title() for fig in lateral.values())


def test_the_torque_figure_draws_each_joints_limits_and_the_tip_error_its_norm(figures):
    run = fake_run("lateral", "projector")
    _, figs = figures(run)
    torque_axes = figs["torques.png"].axes
    assert len(torque_axes) == 7
    for j, ax in enumerate(torque_axes):
        levels = {float(line.get_ydata()[0]) for line in ax.lines if line.get_linestyle() == "--"}
        assert {LIMITS[0][j], LIMITS[1][j]} <= levels
        low, high = ax.get_ylim()
        assert low < LIMITS[0][j] and high > LIMITS[1][j]  # the limits in view
        assert "peak" in ax.get_ylabel() and JOINTS[j] in ax.get_ylabel()
    ax = figs["tip_error.png"].axes[0]
    expected = 1e3 * np.linalg.norm(run.log["tooltip_ref"] - run.log["tooltip"], axis=1)
    np.testing.assert_allclose(ax.lines[0].get_ydata(), expected)
    assert ax.get_ylabel() == "tool-tip error [mm]"


def test_the_rcm_bound_stays_in_view_when_D_is_far_below_it(figures):
    _, figs = figures(fake_run("lateral", "projector", D_scale=1e-6))
    ax = figs["rcm_distance.png"].axes[0]
    assert ax.get_ylim()[1] > 0.5
    assert any("0.5 mm" in t for t in legend_texts(figs["rcm_distance.png"]))


def sweep_row(run: int, stable: bool, D: float) -> dict:
    return {
        "run": run, "stable": stable, "stop_reason": "completed", "rcm_distance_max_m": D,
        "rcm_distance_max_collision_m": D, "tooltip_error_max_m": 2e-3,
        "tooltip_error_rms_m": 1e-3, "posture_recovery_error_deg": 0.1, "solver_failures": 0,
        "error": None,
    }  # fmt: skip


def test_the_sweep_plot_is_labelled_with_integer_runs_and_its_bound_in_view():
    rows = [sweep_row(0, True, 2e-4), sweep_row(1, True, 3e-4), sweep_row(2, False, 1e-4)]
    summary = summarize_sweep(rows, runs=3) | {"scenario": "paper", "solver": "projector"}
    fig = sweep_figure(SweepResult(rows, summary))
    try:
        D_axes, tip_axes, strip = fig.axes
        assert D_axes.get_ylim()[1] > 1.0  # the 1 mm line, though every D is below 0.3 mm
        assert any("1 mm" in t for t in legend_texts(fig))
        assert D_axes.get_ylabel() and tip_axes.get_ylabel() and strip.get_ylabel()
        assert strip.get_xlabel().startswith("run")
        fig.canvas.draw()
        ticks = [t for t in strip.get_xticks() if strip.get_xlim()[0] <= t <= strip.get_xlim()[1]]
        assert ticks and all(float(t).is_integer() for t in ticks)
        outcomes = [t.get_text() for t in strip.get_legend().texts]
        assert outcomes == ["stable, D <= 1 mm", "stable, D > 1 mm", "unstable"]
        assert "[projector]" in fig.get_suptitle()
    finally:
        plt.close(fig)


def test_the_sweep_plot_s_title_stays_within_the_figure():
    """A long name and 200 runs: on one line above the D panel (the legends to its right) the
    title ran past the figure's left edge."""
    rows = [sweep_row(i, True, 2e-4) for i in range(200)]
    summary = summarize_sweep(rows, runs=200)
    fig = sweep_figure(SweepResult(rows, summary | {"scenario": "lateral_redundancy",
                                                    "solver": "projector"}))  # fmt: skip
    try:
        fig.canvas.draw()
        texts = [fig._suptitle, *(ax.title for ax in fig.axes)]
        for text in (t for t in texts if t is not None and t.get_text()):
            box = text.get_window_extent()
            assert box.x0 >= 0.0 and box.x1 <= fig.bbox.width, text.get_text()
    finally:
        plt.close(fig)


def test_hqp_run_writes_the_tip_error_and_torque_figures(tmp_path, capsys):
    status = cli_main(
        [
            "run",
            str(without_events(CONFIGS / "paper.yaml", tmp_path)),
            "--duration",
            "0.1",
            "--quiet",
            "--out",
            str(tmp_path),
        ]
    )
    assert status == 0
    assert "tip_error.png, torques.png" in capsys.readouterr().out
    for name in ("rcm_distance.png", "tooltip.png", "joints.png", "tip_error.png", "torques.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_documentation_shows_small_stills_of_the_three_scenarios():
    from conftest import ROOT, documentation

    readme = documentation()
    stills = sorted((ROOT / "docs" / "figures").glob("still_*.png"))
    for scenario in ("paper", "lateral", "virtual_fixture"):
        assert any(p.name.startswith(f"still_{scenario}_") for p in stills), scenario
    for path in stills:
        assert f"figures/{path.name})" in readme, path.name
        assert path.stat().st_size < 300_000, path.name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
