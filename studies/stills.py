"""The README's stills of the paper, lateral and virtual-fixture scenarios: frames of
``hqp run --stills`` (``hqp.viz.render.Recorder``), each at a moment the scenario is about.

    MUJOCO_GL=egl python studies/stills.py     # writes docs/figures/still_*.png

A still is what ``hqp run CONFIG --stills T --camera VIEW`` writes as ``still_<T>s.png``; here
each is renamed after its scenario and camera.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from common import CONFIGS, FIGURES, ROOT, parser

import hqp
from hqp.sim.run import simulate
from hqp.viz.render import CAMERAS, Recorder, VideoOptions

#: (scenario, camera, times [s]): what each still shows
STILLS = [
    ("paper", "overview", (3.5,)),  # the collision on link 3 (the green obstacle), D in mm
    ("paper", "closeup", (2.0,)),  # the tool inserted along its reference to the target
    ("lateral", "closeup", (6.5,)),  # the tip on its circle at depth, after the collision
    ("virtual_fixture", "closeup", (2.2,)),  # the tip held on the tissue plane (red: active)
]


def still(name: str, camera: str, times: tuple[float, ...]) -> list[Path]:
    """Run ``configs/<name>.yaml`` up to the last of ``times`` and keep the stills."""
    scenario = hqp.load_scenario(CONFIGS / f"{name}.yaml")
    written = []
    with tempfile.TemporaryDirectory() as tmp:
        options = VideoOptions(camera=CAMERAS[camera], stills=times, stills_dir=Path(tmp))
        recorder = Recorder(options)
        simulate(scenario, duration=max(times) + 0.01, sink=recorder)
        for path, t in zip(recorder.stills, times, strict=True):
            target = FIGURES / f"still_{name}_{camera}_{t:g}s.png"
            shutil.copy(path, target)
            written.append(target)
    return written


def main(argv: list[str]) -> int:
    parser("stills.py", __doc__).parse_args(argv)
    for name, camera, times in STILLS:
        for path in still(name, camera, times):
            print(f"{path.relative_to(ROOT)}: {path.stat().st_size / 1e3:.0f} kB")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
