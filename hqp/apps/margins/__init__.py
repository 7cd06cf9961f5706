"""Stability margins of a scenario against real-arm conditions (``hqp margins``), by bisection
on closed-loop runs.

Three quantities, each searched alone from the scenario as its file gives it (the others as
the file has them):

- the **command latency** d (whole control periods, ``simulation.link.command_latency``): the
  largest d that passes, reported in ms (``latency_margin_ms``);
- the **packet loss** f (``simulation.link.packet_loss``, in bursts of up to ``burst`` packets,
  losses drawn with ``seed``): the largest f that passes (``packet_loss_margin``);
- the **payload mass error** e [kg] (``simulation.plant.payload_error.mass``, the plant's
  payload against ``robot.payload``), both signs: a heavier and a lighter tool than the
  controller knows (lighter only down to no payload at all); the smaller of the two magnitudes
  is ``payload_margin_kg``, each is recorded.

A run *passes* when it completes (stable), its D max (the RCM distance, ``rcm_distance_max_m``;
not checked without a trocar) is at most ``d_max_m`` and its tool-tip error max at most
``tip_error_m``. The nominal run (the file's own values) is run first: where it fails, every
margin is null, with the reason, rather than a number. Otherwise each search evaluates the end
of its range; if that passes, the margin is the range's end (``beyond_range``); else it bisects
between the largest value known to pass and the smallest known to fail, ``points`` values a
round, until the two are within the search's tolerance (1 period for the latency). The margin
is the largest value seen to pass below the smallest seen to fail: failure is assumed monotonic
in each quantity, and where the evaluated points contradict that (a pass above a failure) the
search says so (``monotonic``, ``contradictions``).

The rounds' runs (every search's points of a round together) go to the sweep's back ends
(``hqp.apps.sweep.runner.Backend``: local processes, or a Dask cluster); the points a round
evaluates do not depend on the workers, so neither do the margins.
"""

from hqp.apps.margins.measure import MarginResult, measure_margins
from hqp.apps.margins.report import format_margins, margins_figure, write_margins
from hqp.apps.margins.search import SEARCHES, MarginError, MarginOptions, Search, passes

__all__ = [
    "SEARCHES",
    "MarginError",
    "MarginOptions",
    "MarginResult",
    "Search",
    "format_margins",
    "margins_figure",
    "measure_margins",
    "passes",
    "write_margins",
]
