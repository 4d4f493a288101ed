"""Upper bounds of the reaches `human_models.synthesis` makes in a layout.

`longest_reach_s` bounds the duration (s) of any reach synthesized in a layout by people of the
default `Population`: Fitts' movement time of the longest start-to-target distance for the
slowest person and the largest trial jitter. The envs' time limits (`reach_envs.registration`)
and the drawn layouts (`human_models.layouts.draw`, which keep within their scene's bound) use
it.
"""

from __future__ import annotations

import math

import numpy as np

from human_models.layouts import Layout, get_layout
from human_models.population import Population
from human_models.synthesis import (
    DURATION_JITTER_RANGE,
    MIN_REACH_S,
    START_HEIGHT_SD_M,
    fitts_duration_s,
)

#: the movement-time jitter factor's upper clip (`sample_reach`)
DURATION_JITTER_MAX = DURATION_JITTER_RANGE[1]
#: a person's heading is clipped to ±0.5 rad (`Population.sample`, which has no name for it)
TURN_MAX_RAD = 0.5
#: z-score bound of a person's log-normal speed factor (exp(4 · 0.15) = 1.82; a person slower
#: than that is a 3e-5 draw, and the env's reset check catches it)
SPEED_Z_MAX = 4.0
#: the speed factor of that slowest person
SLOWEST_SPEED_FACTOR = math.exp(SPEED_Z_MAX * Population().log_speed_sd)
#: bound (m) of the start's height jitter: 4 SD of `START_HEIGHT_SD_M` (`_reach_ends`)
START_HEIGHT_JITTER_M = 4.0 * START_HEIGHT_SD_M
#: Height (m) above the previous target where a reach of a continuous task starts.
CHAINED_START_LIFT_M = 0.02


def _start_spread_m(layout: Layout, start: int) -> float:
    """How far (m) a synthesized reach's first hand position can be from ``starts[start]``:
    the person's place offset and heading, the start disc and the height jitter."""
    pop = Population()
    offset = math.hypot(pop.base_offset_max_m, pop.base_offset_max_m)
    arm = layout.starts[start, :2] - layout.human_bases[start, :2]
    turn = 2.0 * math.sin(TURN_MAX_RAD / 2.0) * float(np.linalg.norm(arm))
    return offset + turn + layout.start_radius_m + START_HEIGHT_JITTER_M


def longest_reach_s(layout: Layout | str) -> float:
    """Upper bound (s) of a reach synthesized in `layout`: Fitts' movement time of the
    longest start-to-target distance (the start spread and the end point's 0.8-radius disc
    included; in a chained task also target to target) for the slowest person
    (`SPEED_Z_MAX`) and the largest trial jitter, at least `MIN_REACH_S`."""
    lay = get_layout(layout)
    slowest = SLOWEST_SPEED_FACTOR
    starts = [(lay.starts[s], _start_spread_m(lay, s)) for s in range(lay.n_starts)]
    lift = np.array([0.0, 0.0, CHAINED_START_LIFT_M])
    if lay.sequences:  # a reach of a task sequence may start at the previous target
        starts += [(p + lift, 0.0) for p in lay.targets]
    longest = MIN_REACH_S
    for k in range(lay.n_targets):
        r = float(lay.target_radius_m[k])
        far = max(float(np.linalg.norm(lay.targets[k] - p)) + spread for p, spread in starts)
        mt = fitts_duration_s(far + 0.8 * r, 2.0 * r, slowest) * DURATION_JITTER_MAX
        longest = max(longest, mt)
    return longest
