"""The README's "Reproducing the paper" quotes its variations of the shipped configurations
(no armature, no friction, the model 10 % off, the feed-forward) as ``studies/paper.py``
last measured them (``studies/paper.json``, ``variations/...``): nothing is run here."""

from __future__ import annotations

import json

from conftest import ROOT, documentation

STUDY = json.loads((ROOT / "studies" / "paper.json").read_text())
README = " ".join(documentation().split())  # (line breaks as spaces)


def _variation(key: str) -> dict:
    return STUDY[f"variations/{key}"]


def _stop(key: str) -> str:
    """Where the variation stopped [s], as the README writes it."""
    result = _variation(key)
    assert not result["stable"]
    return f"{result['simulated_s']:.3g} s"


def _mm(values: list[float]) -> str:
    """A range of lengths [m] as the README writes it in mm (one value where both ends round
    to it)."""
    lo, hi = 1e3 * min(values), 1e3 * max(values)
    dash = "\N{EN DASH}"
    digits = 3 if hi < 1 else 1
    if f"{lo:.{digits}f}" == f"{hi:.{digits}f}":
        return f"{hi:.{digits}f} mm"
    return f"{lo:.{digits}f}{dash}{hi:.{digits}f} mm"


def test_the_robot_without_armature_or_friction_stops_where_the_readme_says():
    assert f"stops at {_stop('paper/no_armature_no_friction/6s')}, right after" in README
    # paper_improved with its retuned A7 posture stiffness runs without the armature
    no_armature = _variation("paper_improved/no_armature/6s")
    assert no_armature["stable"]
    tip = 1e3 * no_armature["tooltip_error_max_m"]
    assert f"it now completes the 6 s (tip error {tip:.2f} mm)" in README
    assert f"(at {_stop('paper/no_friction/30s')} A1 exceeds twice its velocity" in README
    reason = _variation("paper/no_friction/30s")["stop_reason"]
    assert "joint A1" in reason and "over 2x its velocity limit" in reason


def test_the_model_error_and_feedforward_numbers_are_the_studys():
    def d_max(estimator: str) -> list[float]:
        return [
            _variation(f"paper_improved/mass_scale_{s}/{estimator}/6s")["rcm_distance_max_m"]
            for s in ("0.9", "1.1")
        ]

    observer, sensor = _mm(d_max("observer")), _mm(d_max("sensor"))
    assert f"D max is {observer} with the observer against {sensor} with an ideal" in README
    for config in ("paper.yaml", "paper_improved"):
        tip = _variation(f"{config.removesuffix('.yaml')}/feedforward/6s")["tooltip_error_max_m"]
        assert f"{config}: {1e3 * tip:.2f} mm" in README
