"""HINT: Human-INtended Target prediction with a recurrent network and Precision Averaging.

HINT paper, "Predicting the Target in Human-Robot Manipulation Tasks", Sec. 2 and Fig. 2:

- the hand position (x, y, z) at each frame goes through 4 dense layers of 128 units (tanh), an LSTM
  of 128 hidden units, then dense 128, 64 (tanh) and 2 (linear): the target estimate
  ``p_new = (x, y)``. By default (`HintConfig.hand_residual`, our departure) the hand's own
  (x, y) is added to that output, a skip connection: the layers learn the target's offset from
  the hand, which tends to 0 as the reach ends;
- a precision branch reads ``[p_new, the 64-unit features]`` through dense 32, 16 (tanh) and 4
  (linear): the 2×2 precision ``Σ_new⁻¹`` of ``p_new`` (kept positive definite here, see
  `precision_from_outputs`);
- the Precision Averaging recurrent layer (Eq. 1) fuses ``(p_new, Σ_new⁻¹)`` with the previous
  averaged ``(p_old, Σ_old⁻¹)``, discounted by γ (`precision_average_step`);
- training minimizes the squared error between the averaged estimate and the true target position;
- classification: "the class with the minimum distance to the predicted target position".

Units and frames. Inputs and outputs of the network are normalized: the hand position is taken
relative to the centroid of the layout's targets (`baselines.features.targets_origin`, metres,
world axes) and divided by a length scale (`HintConfig.scale_m`, default: the RMS distance of the
targets from their centroid in the table plane); the target (x, y) is normalized the same way.
`Belief.mean` is (x, y) in metres, world frame; `Belief.precision` is 2×2 in 1/m².

Streaming. `HintPredictor.update` runs ONE LSTM step plus the dense layers and one Precision
Averaging step; the LSTM state (h, c) and the averaged (p, Σ⁻¹) are kept between calls. A dropout
frame (NaN hand) is skipped: network state and belief stay as they were. Training drops the NaN
frames of each reach the same way, so the network is trained on exactly what it sees online, and
`HintPredictor.predict_sequence` (the whole reach in one batch) equals frame-by-frame `update`.

The package: `config` (`HintConfig`), `net` (the network and Precision Averaging), `predictor`
(`HintPredictor`).
"""

from baselines.hint.config import DEVICES, PROBS_KINDS, HintConfig, ProbsKind
from baselines.hint.net import (
    HintNet,
    precision_average,
    precision_average_step,
    precision_from_outputs,
)
from baselines.hint.predictor import HintPredictor, default_scale_m

__all__ = [
    "DEVICES",
    "PROBS_KINDS",
    "HintConfig",
    "HintNet",
    "HintPredictor",
    "ProbsKind",
    "default_scale_m",
    "precision_average",
    "precision_average_step",
    "precision_from_outputs",
]
