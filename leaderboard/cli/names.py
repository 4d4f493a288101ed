"""The names the commands offer as choices, written out: building a parser (and so every
``--help``) imports no numpy, scipy, gymnasium or torch. Each tuple mirrors its table, named
beside it; ``tests/test_cli_errors.py`` checks that they stay equal."""

from __future__ import annotations

#: `human_models.layouts.LAYOUT_NAMES`
LAYOUTS: tuple[str, ...] = (
    "sort_bins",
    "grid_2x2",
    "grid_3x3",
    "hint_grid",
    "handover",
    "assembly",
)
#: `human_models.sensors.SENSOR_NAMES`
SENSORS: tuple[str, ...] = ("none", "vicon120", "kinect30", "depthcam30", "mediapipe30")
#: `baselines.available()` (the built-ins: `baselines.registry.BUILTINS`)
PREDICTORS: tuple[str, ...] = (
    "constant_velocity",
    "fst_trans",
    "gmm",
    "hint",
    "inverse_planning",
    "ltd_gcn",
    "medirl",
    "nearest_direction",
    "oracle",
    "pft",
    "popnet",
    "random",
    "zero_velocity",
)
#: `reach_envs.ENV_IDS`
ENV_IDS: tuple[str, ...] = (
    "ReachEnvs/SortBins-v0",
    "ReachEnvs/Grid2x2-v0",
    "ReachEnvs/Grid3x3-v0",
    "ReachEnvs/HintGrid-v0",
    "ReachEnvs/Handover-v0",
    "ReachEnvs/Assembly-v0",
)
#: `reach_envs.policies.SCRIPTED_POLICIES`
SCRIPTED_POLICIES: tuple[str, ...] = ("oracle", "wait", "random")
#: `baselines.minari_record.POLICIES`
RECORD_POLICIES: tuple[str, ...] = (*SCRIPTED_POLICIES, "threshold", "run")
#: `baselines.rl.algos_for(Discrete(2))`: the SB3 algorithms that fit the scenes' actions
DISCRETE_ALGOS: tuple[str, ...] = ("ppo", "a2c", "dqn")
#: (`baselines.rl.ACTIONS_AUTO`, *`baselines.rl.ACTION_MODES`)
ACTION_MODES: tuple[str, ...] = ("auto", "targets", "top")
#: `human_models.recorded.FORMATS`
FORMATS: tuple[str, ...] = ("auto", "csv", "npz", "c3d")
#: `human_models.recorded.UNITS`
UNITS: tuple[str, ...] = ("m", "cm", "mm")
#: `human_models.datasets.DATASETS`
DATASETS: tuple[str, ...] = ("kinect_intent", "roag")
#: `human_models.twin.TWIN_SENSORS` (its keys: the datasets a twin is made of)
TWIN_DATASETS: tuple[str, ...] = ("kinect_intent", "roag")
#: `leaderboard.protocol.suites.SUITE_NAMES`
SUITES: tuple[str, ...] = ("quick", "standard", "recorded")
