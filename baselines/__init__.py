"""Intent predictors (PFT, GMM, HINT, MEDIRL, FST-Trans and references), their contract and
the wrappers that put them into the environments."""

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

__all__ = [
    "Belief",
    "Frame",
    "Predictor",
    "PredictorConfig",
    "available",
    "frames_of",
    "make",
    "register",
    "registry",
]
