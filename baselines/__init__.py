"""Intent predictors (PFT, GMM, HINT, MEDIRL, FST-Trans and references), their contract and
the wrappers that put them into the environments.

Importing the package registers every built-in predictor: `available()` lists them and
`make(name, **config)` builds one.
"""

# Registration side effects: each module registers its predictors with `@register`.
from baselines import (  # noqa: F401
    forecast_baselines,
    fst_trans,
    gmm,
    hint,
    medirl,
    pft,
    reference,
)
from baselines.base import (
    Belief,
    Frame,
    Predictor,
    PredictorConfig,
    available,
    frames_of,
    make,
    register,
    registry,
)
from baselines.io import CheckpointError, load_predictor
from baselines.wrappers import BeliefRankActions, PredictorObservation, ThresholdCommit

__all__ = [
    "Belief",
    "BeliefRankActions",
    "CheckpointError",
    "Frame",
    "Predictor",
    "PredictorConfig",
    "PredictorObservation",
    "ThresholdCommit",
    "available",
    "frames_of",
    "load_predictor",
    "make",
    "register",
    "registry",
]
