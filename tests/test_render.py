"""Videos, stills and the live viewer (hqp.viz.render): the MP4 decodes with the frames expected
and shows motion, the markers are in the scene, rendering leaves the run alone, and what
keeps a picture from being made is one line and exit status 2. Short, small runs."""

from __future__ import annotations

import sys

import mujoco
import numpy as np
import pytest
from conftest import CONFIGS, without_events

import hqp
from hqp.apps.cli import main as cli_main
from hqp.sim.mujoco_plant import MujocoPlant
from hqp.sim.run import simulate
from hqp.viz import encoder, render

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")

PAPER = CONFIGS / "paper.yaml"
SMALL = ["--resolution", "160x120"]


def paper(folder) -> str:
    """paper.yaml without its collision, for runs shorter than its start (as the CLI requires)."""
    return str(without_events(PAPER, folder))


def decode(path) -> np.ndarray:
    """The video's frames, (frames, height, width, 3) uint8."""
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3) for raw in reader]
    return np.array(frames)


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def renderer_works():
    """Skip where no offscreen OpenGL context can start (set MUJOCO_GL=egl headless)."""
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    try:
        mujoco.Renderer(model, 16, 16).close()
    except Exception as error:  # pragma: no cover - depends on the machine
        pytest.skip(f"no offscreen renderer here: {error}")


def test_frame_ticks_follow_the_frame_rate():
    assert render.frame_ticks(500, 0.001, 30.0) == [round(i * 1000 / 30) for i in range(15)]
    assert len(render.frame_ticks(6000, 0.001, 30.0)) == 180
    assert render.frame_ticks(10, 0.001, 30.0) == [0]


def test_hqp_run_video_decodes_with_its_frames_and_motion(renderer_works, tmp_path, capsys):
    video = tmp_path / "run.mp4"
    args = ["run", paper(tmp_path), "--duration", "1.0", "--quiet", "--no-figures", "--out"]
    status = cli_main([*args, str(tmp_path), "--video", str(video), "--camera", "closeup",
                       "--stills", "0.5", "--resolution", "320x240"])  # fmt: skip
    assert status == 0
    out = capsys.readouterr().out
    assert f"video: {video}: 30 frames at 30 fps" in out
    assert "(320x240)" in out
    frames = decode(video)
    assert frames.shape == (30, 240, 320, 3)
    below_text = frames[:, 100:].astype(int)  # (the overlay's numbers change anyway)
    moved = (np.abs(below_text[-1] - below_text[0]) > 24).any(axis=-1)
    assert moved.sum() > 60  # pixels of the arm and the tool that moved
    assert np.abs(frames[1:].astype(int) - frames[:-1]).mean(axis=(1, 2, 3)).min() > 0
    still = tmp_path / "still_0.5s.png"
    assert still.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = (tmp_path / "summary.json").read_text()
    assert '"video_frames": 30' in summary and '"render_time_s"' in summary


def test_hqp_compare_video_puts_both_solvers_side_by_side(renderer_works, tmp_path, capsys):
    args = ["compare", str(CONFIGS / "virtual_fixture.yaml"), "--duration", "0.2", "--quiet"]
    status = cli_main([*args, "--out", str(tmp_path), "--video", *SMALL])
    assert status == 0
    assert "projector | cascade_qp side by side, 6 frames" in capsys.readouterr().out
    frames = decode(tmp_path / "compare.mp4")
    assert frames.shape == (6, 120, 320, 3)
    for solver in ("projector", "cascade_qp"):
        assert decode(tmp_path / solver / "video.mp4").shape == (6, 120, 160, 3)


def test_the_markers_are_in_the_scene(renderer_works):
    scenario = hqp.load_scenario(CONFIGS / "virtual_fixture.yaml")
    robot = hqp.build_robot(scenario.robot)
    plant = MujocoPlant(scenario, robot)
    plant.reset(*hqp.initial_state(scenario))
    controller = hqp.build_controller(scenario, None, robot)
    out = controller.compute(0.0, plant.q, plant.qdot, None, np.zeros(7))  # (tau_applied: tick 0)
    markers = render.Markers(plant, controller, scenario, 5.0)
    scene = mujoco.MjvScene(plant.model, maxgeom=1000)
    markers.add(scene, out)
    kinds = [int(scene.geoms[i].type) for i in range(scene.ngeom)]
    geom = mujoco.mjtGeom
    assert kinds[0] == geom.mjGEOM_CYLINDER  # the trocar
    assert kinds.count(geom.mjGEOM_LINE) == len(markers.path) - 1 > 10  # the reference's path
    assert kinds.count(geom.mjGEOM_BOX) == 1  # the tissue plane
    np.testing.assert_allclose(scene.geoms[scene.ngeom - 1].pos, [0.0, 0.552121, 0.047879])
    text = markers.text(0.0, out)
    assert text[0].startswith("virtual_fixture [cascade_qp]")
    assert text[1].startswith("D = ") and "tip error = " in text[1]
    assert text[2].startswith("fixture tissue: h = ")


def test_rendering_leaves_the_run_unchanged(renderer_works, tmp_path, paper_scenario):
    plain = simulate(paper_scenario, duration=0.1)
    options = render.VideoOptions(path=tmp_path / "v.mp4", size=(64, 48))
    recorder = render.Recorder(options)
    watched = simulate(paper_scenario, duration=0.1, sink=recorder)
    assert recorder.frames == 3
    for key, value in plain.log.items():
        np.testing.assert_array_equal(watched.log[key], value, err_msg=key)


def test_a_missing_video_extra_is_one_line_and_exit_2(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # (import raises ImportError)
    status = cli_main(
        [
            "run",
            paper(tmp_path),
            "--quiet",
            "--video",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    assert status == 2
    assert "pip install 'hqp[video]'" in one_error_line(capsys)
    assert not (tmp_path / "o" / "summary.json").exists()  # stopped before the run


def test_a_renderer_that_cannot_start_is_one_line_and_exit_2(monkeypatch, tmp_path, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("eglInitialize failed\nmore detail")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    status = cli_main(["run", paper(tmp_path), "--quiet", "--video", "--out", str(tmp_path)])
    assert status == 2
    err = one_error_line(capsys)
    assert "offscreen renderer cannot start" in err and "eglInitialize failed" in err
    assert "MUJOCO_GL=egl" in err


@pytest.mark.parametrize(
    ("option", "words"),
    [
        (["--resolution", "641x480"], "even numbers"),
        (["--resolution", "big"], "WIDTHxHEIGHT"),
        (["--camera", "1,2"], "AZIMUTH,ELEVATION,DISTANCE"),
        (["--fps", "0"], "must be a finite number > 0"),
        (["--stills", "1,-2"], ">= 0"),
    ],
)
def test_bad_video_options_exit_2(option, words, capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_:
        cli_main(["run", paper(tmp_path), "--video", *option])
    assert exit_.value.code == 2
    assert words in capsys.readouterr().err


def test_more_frames_than_ticks_is_one_line_and_exit_2(tmp_path, capsys):
    args = ["run", paper(tmp_path), "--quiet", "--video", "--fps", "2000", "--out", str(tmp_path)]
    assert cli_main(args) == 2
    assert "at most 1000 fps with a control period of 0.001 s" in one_error_line(capsys)


def test_a_still_after_the_runs_end_is_one_line_and_exit_2(tmp_path, capsys):
    args = ["run", paper(tmp_path), "--quiet", "--duration", "0.5", "--stills", "0.2,7"]
    assert cli_main([*args, "--out", str(tmp_path)]) == 2
    assert "stills at 7 s: after the run's end (0.5 s)" in one_error_line(capsys)


def test_an_unknown_model_camera_is_one_line_and_exit_2(renderer_works, tmp_path, capsys):
    args = ["run", paper(tmp_path), "--quiet", "--stills", "0", "--camera", "name:top"]
    assert cli_main([*args, "--out", str(tmp_path)]) == 2
    assert "camera 'top': no such camera in the model" in one_error_line(capsys)


def test_hqp_view_without_a_display_says_so_and_exits_2(monkeypatch, capsys, tmp_path):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert cli_main(["view", paper(tmp_path)]) == 2
    err = one_error_line(capsys)
    assert "no display (DISPLAY and WAYLAND_DISPLAY are unset)" in err


def test_hqp_view_with_a_display_it_cannot_open_exits_2(monkeypatch, capsys, tmp_path):
    pytest.importorskip("glfw")
    monkeypatch.setenv("DISPLAY", ":97")  # (no X server there)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert cli_main(["view", paper(tmp_path)]) == 2
    assert "GLFW cannot open the display (DISPLAY=:97)" in one_error_line(capsys)


def test_an_encoder_that_fails_mid_run_is_one_line_and_exit_2(
    renderer_works, monkeypatch, tmp_path, capsys
):
    class Failing:
        def __init__(self) -> None:
            self.sent = 0

        def send(self, frame) -> None:
            self.sent += 1
            if self.sent > 3:
                raise BrokenPipeError("ffmpeg exited: disk full")

        def close(self) -> None:
            pass

    monkeypatch.setattr(encoder, "_ffmpeg_writer", lambda *args: Failing())
    args = ["run", paper(tmp_path), "--duration", "0.5", "--quiet", "--video", *SMALL]
    assert cli_main([*args, "--out", str(tmp_path)]) == 2
    err = one_error_line(capsys)
    # (at the next frame, or at the end if the run got there first)
    assert err.startswith("hqp run: video: ffmpeg") and err.endswith("ffmpeg exited: disk full")
    assert "controller stopped" not in err


class FakeViewer:
    """What ``hqp view`` uses of ``mujoco.viewer.launch_passive``'s handle; it closes itself
    after ``frames`` syncs."""

    def __init__(self, model, frames: int) -> None:
        import contextlib

        self.cam = mujoco.MjvCamera()
        self.user_scn = mujoco.MjvScene(model, maxgeom=1000)
        self.syncs, self.texts, self.frames, self.closed = 0, [], frames, False
        self.lock = contextlib.nullcontext

    def is_running(self) -> bool:
        return self.syncs < self.frames and not self.closed

    def sync(self) -> None:
        self.syncs += 1

    def set_texts(self, texts) -> None:
        self.texts.append(texts)

    def close(self) -> None:
        self.closed = True


def test_hqp_view_paces_the_run_and_draws_the_markers(monkeypatch, capsys, tmp_path):
    import time

    import mujoco.viewer

    viewers = []

    def launch(model, data, **kwargs):
        viewers.append(FakeViewer(model, frames=1000))
        return viewers[-1]

    monkeypatch.setattr(render, "display_problem", lambda: None)
    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch)
    monkeypatch.setattr(render.LiveView, "wait", lambda self: None)
    begin = time.perf_counter()
    assert cli_main(["view", paper(tmp_path), "--duration", "0.25"]) == 0
    assert time.perf_counter() - begin >= 0.24  # real time
    (viewer,) = viewers
    assert viewer.closed
    assert viewer.syncs == len(range(0, 250, round(1000 / render.VIEW_FPS)))
    assert viewer.user_scn.ngeom > 10  # the trocar, the path, the tip, the reference
    assert viewer.cam.type == mujoco.mjtCamera.mjCAMERA_FREE
    np.testing.assert_allclose(viewer.cam.lookat[:2], [0.0, 0.5 + 0.45 * (0.0 - 0.5)])
    assert "paper [projector]" in viewer.texts[-1][2] and "D = " in viewer.texts[-1][2]
    assert "hqp view: completed" in capsys.readouterr().out


def test_closing_the_viewer_stops_the_run(monkeypatch, capsys, tmp_path):
    import mujoco.viewer

    monkeypatch.setattr(render, "display_problem", lambda: None)
    monkeypatch.setattr(
        mujoco.viewer, "launch_passive", lambda model, data, **kwargs: FakeViewer(model, 3)
    )
    monkeypatch.setattr(render.LiveView, "wait", lambda self: None)
    assert cli_main(["view", paper(tmp_path), "--duration", "5"]) == 0
    assert "hqp view: interrupted at t = 0.0" in capsys.readouterr().out


def test_side_by_side_holds_the_shorter_videos_last_frame(tmp_path):
    paths = []
    for n, shade in ((5, 60), (3, 200)):
        path = tmp_path / f"{n}.mp4"
        writer = encoder._ffmpeg_writer(path, (32, 16), 30.0)
        for _ in range(n):
            writer.send(np.full((16, 32, 3), shade, dtype=np.uint8))
        writer.close()
        paths.append(path)
    assert render.side_by_side(paths, tmp_path / "both.mp4") == 5
    frames = decode(tmp_path / "both.mp4").astype(int)
    assert frames.shape == (5, 16, 64, 3)
    assert abs(frames[-1, :, :32].mean() - 60) < 8 and abs(frames[-1, :, 32:].mean() - 200) < 8
