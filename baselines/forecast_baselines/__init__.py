"""Joint-motion forecasting: the shared machinery and the comparators of FST-Trans.

What lives here (FST-Trans itself is `baselines.fst_trans`), one concern a module:

- `motion`: the orthonormal DCT-II basis (`dct_matrix`) and the padding of a history with its
  last frame (Mao et al. 2019, "Learning Trajectory Dependencies for Human Motion Prediction"
  (LTD), Sec. 3.1; FST-Trans Eqs. 1–2), training windows cut from the *continuous* motion of
  task sequences (`sequence_motions`, `motion_windows`) in body-centred coordinates, and the
  zero-velocity forecast (the last pose held);
- `metrics`: MPJPE and FDE (FST-Trans Sec. 4.2);
- `training`: the training loop of the torch forecasters;
- `predictor`: `ForecastPredictor`, the streaming predictor all forecasters share (it keeps the
  last H frames, forecasts F future frames on every update and turns the forecast hand path into
  target probabilities), and the zero-velocity predictor ``"zero_velocity"``;
- `ltd_gcn`: `LtdGcn`, a DCT + graph-convolution network with a learnable adjacency in the style
  of LTD, ``"ltd_gcn"``.

Coordinates: a forecaster sees a window in *local* coordinates, metres, world axes, origin at the
neck of the last history frame (``joints[H-1, 0]``); world positions are that plus the origin. The
subjects of every layout face the same way, so a translation (no rotation) is enough.
"""

from baselines.forecast_baselines.ltd_gcn import (
    GCBlock,
    GraphConv,
    LtdGcn,
    LtdGcnConfig,
    LtdGcnPredictor,
)
from baselines.forecast_baselines.metrics import fde, mpjpe, mpjpe_per_frame
from baselines.forecast_baselines.motion import (
    HAND_JOINT,
    NECK,
    dct_matrix,
    fill_missing,
    motion_windows,
    pad_history,
    sequence_motions,
    zero_velocity,
)
from baselines.forecast_baselines.predictor import (
    INTENT_RULES,
    ForecastConfig,
    ForecastPredictor,
    IntentRule,
    NetForecastPredictor,
    ZeroVelocityPredictor,
    intent_probs,
)
from baselines.forecast_baselines.training import (
    joint_mpjpe_loss,
    numpy_to_state,
    state_to_numpy,
    train_forecaster,
)

__all__ = [
    "HAND_JOINT",
    "INTENT_RULES",
    "NECK",
    "ForecastConfig",
    "ForecastPredictor",
    "GCBlock",
    "GraphConv",
    "IntentRule",
    "LtdGcn",
    "LtdGcnConfig",
    "LtdGcnPredictor",
    "NetForecastPredictor",
    "ZeroVelocityPredictor",
    "dct_matrix",
    "fde",
    "fill_missing",
    "intent_probs",
    "joint_mpjpe_loss",
    "motion_windows",
    "mpjpe",
    "mpjpe_per_frame",
    "numpy_to_state",
    "pad_history",
    "sequence_motions",
    "state_to_numpy",
    "train_forecaster",
    "zero_velocity",
]
