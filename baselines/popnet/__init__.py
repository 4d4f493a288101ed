"""PopNet: a population-trained, target-agnostic network for early intent prediction.

The network is trained once on large, diverse synthesized populations (`randomize`: every
layout of `human_models.layouts` and copies drawn by `human_models.layouts.draw`, people drawn
around the ``recorded`` population of `human_models.population`, random trackers between the
`human_models.sensors` presets, synthesis seeds from 1,000,000 on, clear of the leaderboard's)
and shipped as ``baselines/weights/popnet_default.npz``. On a new task `fit` only calibrates
it (one temperature, the weights frozen).

Inputs (`features`): a Kalman-filtered hand state on the frame times (dropouts predicted,
outliers gated), in the reach frame (differences of positions only, so translating the scene
and the person together changes nothing). A GRU reads the hand's start-relative motion on a
fixed clock (`stream`: the same sequence at 30 and 120 Hz); each target is a token (its offset
from the hand and from the start, the angles and path distances to it), scored by one shared
MLP with the GRU state (`net`); a softmax over the K tokens gives the belief, so one network
serves any K and unseen layouts. The task prior's log is added to the logits.

The package: `config` (`PopNetConfig`), `features` (`HandFilter`, tokens), `stream`
(`ReachEncoder`: one reach frame by frame, online and for training), `net` (`PopNetModule`),
`training` (loss, temperature), `randomize` (the pretraining populations), `predictor`
(`PopNet`, its `pretrain`).
"""

from baselines.popnet.config import FILTER_KINDS, HEAD_KINDS, PopNetConfig
from baselines.popnet.features import HandFilter, reach_frame, token_features
from baselines.popnet.net import PopNetModule
from baselines.popnet.predictor import PopNet, shipped_path
from baselines.popnet.randomize import (
    PRETRAIN_SEED,
    population_sets,
    random_layout,
    random_sensor,
    recorded_population,
    set_recipe,
)
from baselines.popnet.stream import ReachEncoder, encode_reach

__all__ = [
    "FILTER_KINDS",
    "HEAD_KINDS",
    "PRETRAIN_SEED",
    "HandFilter",
    "PopNet",
    "PopNetConfig",
    "PopNetModule",
    "ReachEncoder",
    "encode_reach",
    "population_sets",
    "random_layout",
    "random_sensor",
    "reach_frame",
    "recorded_population",
    "set_recipe",
    "shipped_path",
    "token_features",
]
