"""The README's table: the shipped iiwa scenarios without a fixture, each run with both solvers
(`hqp compare`'s runs): the largest RCM distance D and tool-tip error, and whether every joint
stayed in its range.

    python studies/headline.py         # writes studies/headline.json, prints the table
"""

from __future__ import annotations

import time

from common import CONFIGS, STUDIES, parser, write_json

import hqp
from hqp.apps.compare import compare

OUT = STUDIES / "headline.json"
SCENARIOS = ["paper", "paper_improved", "torque_limited", "lateral"]


def measure(name: str) -> dict:
    scenario = hqp.load_scenario(CONFIGS / f"{name}.yaml")
    start = time.perf_counter()
    report, runs = compare(scenario)
    row: dict = {"wall_time_s": time.perf_counter() - start}
    for solver, run in runs.items():
        s = run.summary
        row[solver] = {
            key: s.get(key)
            for key in ("stable", "stop_reason", "rcm_distance_max_m", "tooltip_error_max_m",
                        "joint_limit_excess_max_deg", "fixture_penetration_max_m")
        }  # fmt: skip
    row["tau_max_abs_diff_nm"] = report["tau_max_abs_diff_nm"]
    return row


def table(results: dict) -> str:
    lines = [
        "| scenario | solver | D max | tip error max | in range |",
        "|---|---|---:|---:|---|",
    ]
    for name, row in results.items():
        for solver in ("projector", "cascade_qp"):
            s = row[solver]
            if not s["stable"]:
                d, tip = "stopped", "-"
            else:
                d = f"{1e3 * s['rcm_distance_max_m']:.2f} mm"
                tip = f"{1e3 * s['tooltip_error_max_m']:.2f} mm"
            in_range = "yes" if s["joint_limit_excess_max_deg"] == 0.0 else "no"
            lines.append(f"| `{name}.yaml` | {solver} | {d} | {tip} | {in_range} |")
    return "\n".join(lines)


def main() -> None:
    parser("headline.py", __doc__).parse_args()
    results = {name: measure(name) for name in SCENARIOS}
    write_json(OUT, results)
    print(table(results))


if __name__ == "__main__":
    main()
