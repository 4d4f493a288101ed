"""Intent predictors (PFT, GMM, HINT, MEDIRL, FST-Trans and references), their contract and
the wrappers that put them into the environments.

`available()` lists the predictors and `make(name, preset=None, **config)` builds one; the
registry (`baselines.registry`) imports a predictor's module only when it is first asked for,
and the other names below are imported on first use, so ``import baselines`` loads no torch.
It pins torch's CPU kernels first (`baselines.determinism`), so that a network trained here
gives the same numbers on another machine.

The functions of the registry module are bound here by name, so `baselines.registry` is the
function `registry()`; import the module's table as ``from baselines.registry import BUILTINS``.
"""

from __future__ import annotations

from baselines.determinism import pin_kernels
from baselines.registry import available, builtin_modules, get, make, register, registry
from human_models.names import lazy_exports

pin_kernels()  # before any torch import: the same kernels on every x86-64 CPU with AVX2

_EXPORTS = {
    "Belief": "baselines.base",
    "Frame": "baselines.base",
    "Predictor": "baselines.base",
    "PredictorConfig": "baselines.base",
    "frames_of": "baselines.base",
    "normalize_log": "baselines.base",
    "CheckpointError": "baselines.io",
    "load_predictor": "baselines.io",
    "BeliefRankActions": "baselines.wrappers",
    "PredictorObservation": "baselines.wrappers",
    "ThresholdCommit": "baselines.wrappers",
    "CommitRule": "baselines.commit_rules",
    "__version__": "human_models",  # one version for the four packages
}

__all__ = [
    "Belief",
    "BeliefRankActions",
    "CheckpointError",
    "CommitRule",
    "Frame",
    "Predictor",
    "PredictorConfig",
    "PredictorObservation",
    "ThresholdCommit",
    "available",
    "builtin_modules",
    "frames_of",
    "get",
    "load_predictor",
    "make",
    "normalize_log",
    "register",
    "registry",
]

__version__: str  # from human_models, on first use
__getattr__ = lazy_exports(__name__, _EXPORTS)
