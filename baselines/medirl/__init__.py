"""MEDIRL: maximum-entropy deep inverse RL for target prediction in handovers (Mitra et al.,
"Enhanced Human-Robot Collaboration with Intent Prediction using Deep Inverse Reinforcement
Learning"), with LSTM re-tracking (`baselines.retracking`).

The model, equation by equation:

- **MDP** (Sec. III-A): the (x, y) plane cut into an ``n × n`` grid (paper: 30 × 30 over the
  60 × 60 cm workspace; z is ignored, "assumed constant"). By default (``grid_region="reaches"``)
  the grid is the square around the training reaches and the bowls: on `handover` the hand
  starts at x = 0.28 m, 12 cm before the paper's workspace (x ≥ 0.40 m), and the far bowls end at
  x ≈ 0.97 m, so a 60 cm square cannot hold a whole reach; the square is ≈ 78 cm (2.6 cm cells
  instead of 2 cm) and every frame of a reach is a state. ``grid_region="workspace"`` is the
  paper's placement. Deterministic transitions; five forward actions
  `ACTIONS` (up, left, right, up-left, up-right), "forward" = away from the person; an action
  that would leave the grid is not available. Row ``i`` runs forward, column ``j`` to the person's
  left: the grid frame is the world (x, y) turned by a multiple of 90° so that forward is the
  world axis nearest the direction from the person to the targets (``forward="layout"``; +x on
  the built-in layouts, where the person faces +x, so there the grid frame is the world frame;
  a layout fitted to recorded data may face any way). Hand positions outside the grid are
  clamped to the border.
- **Features** (Sec. III-B, Eqs. 3–5), goal-conditioned (one map per target G):
  distance ``f_d = exp(-(|s - s0| + |s - G| - |s0 - G|) / ℓ)`` (Eq. 3: the detour of the path
  through s over the straight start→goal line; ℓ = `detour_scale_m` makes the exponent unitless);
  velocity ``f_v = -(v_des(X_G(s)) - v(s))²`` (Eq. 5) with ``v_des(X) = aX² + bX + c`` (Eq. 4)
  fitted by least squares to hand speed against the distance X to the reach's end point; and the
  squared acceleration ``f_a`` and jerk ``f_j``. For the map used by training and value
  iteration, v(s), a(s), j(s) are kernel-smoothed means of all demonstrations near s (the goal
  enters through X_G(s) and Eq. 3); every feature is min–max normalised over the maps to [0, 1]
  (paper: "(0, 1)"), observed values are clipped to that range.
- **Reward** ``r_G(s) = g(f_G(s), ω)``: a ReLU MLP (paper: 4 hidden layers of 128), output
  ``-softplus`` (our choice: a non-positive reward keeps the sum over paths finite as the horizon
  grows; the paper does not say).
- **Training** (Eqs. 1–2, Wulfmeier et al. 2015): gradient ascent on
  ``log P(D | r) + log P(ω)`` with ``∂L/∂r = μ_D - E[μ]`` (expert minus expected state
  visitation frequencies) back-propagated through g; ``log P(ω)`` is a Gaussian prior = weight
  decay. E[μ] by soft value iteration (Eqs. 7–8) and policy propagation (Eq. 6).
- **Soft values** (Eqs. 6–8). Eq. 7 as converted reads ``V(s) = softmax_a {r(s) + Q(s, a)}``;
  we use the reward of the state *entered*, ``Q_G(s, a) = r_G(s') + V_G(s')``,
  ``V_G(s) = log Σ_a exp Q_G(s, a)``, ``π_G(a | s) = exp(Q_G(s, a) - V_G(s))``, because with it
  ``Π_i π_G(a_i | s_i)`` telescopes to exactly Eq. 9, ``exp(Σ_{i=2..m} r_G(s_i) + V_G(s_m) -
  V_G(s_1))``. Goal cells (within `goal_radius_m` of the target) are absorbing with
  ``V_G = 0``; every other cell starts at ``-inf`` (Algorithm 1's "Initialize V_G = 0" read as
  Ziebart et al.'s goal initialisation) and `horizon` Bellman sweeps give the log-sum over all
  paths of at most `horizon` steps into the goal.
- **Prediction** (Eqs. 9–10, Algorithm 1): per frame the hand's cell is found and only the new
  step's terms are added to a running sum per goal, so an update is O(1) in the frames seen;
  ``log p(G | ψ) = log p(G) + Σ r_G(s_i) + V_G(s_m) - V_G(s_1)`` up to a constant, the sum over
  the cells entered (map rewards; this is exactly Σ log π_G, Eq. 9). With
  ``online_features="observed"`` (default; our reading, not spelled out in the paper) every frame
  also adds ``r_G(s_t; observed) - r_G(s_t; map)``, the reward of the cell with the hand's own
  speed, acceleration and jerk minus its map reward: the paper's expert data carry "velocity,
  acceleration and jerk data at each time instant", and in a cell-only MDP the velocity feature
  can reach the prediction only this way. ``"map"`` leaves it out. Frames before the hand enters
  the grid give no state (the belief stays the prior). The partial path is read as the MDP
  reads it (`forward_projection`): a cell behind the previous one along x keeps the previous row,
  so tracking jitter backwards is no progress rather than a step no action explains (training
  paths are read the same way). Goals are absorbing in prediction as in training
  (`stop_at_goal`): once the path has entered G's goal cells, ``p(ψ | G)`` is that of the path up
  to there with ``V_G = 0``, and the hand settling in the bowl adds nothing for G (without it the
  frames in a near bowl kept charging that bowl and the far bowl behind it alike, and the
  accuracy fell at the end of the reach). A path that leaves G's goal cells again is none of
  G's absorbing paths; it is then scored as if G did not absorb (`goal_exit`).
- **Forecast**: the most likely path under ``π_{G_pred}`` from the current cell to the goal (the
  paper: "future hand trajectory ... obtained from π_{G_pred}"), in `Belief.forecast`, scored by
  `forecast_dtw_cost` against the true remainder (Fig. 3a).

The package, one concern a module: `mdp` (grid, transitions, soft value iteration), `feature_maps`
(Eqs. 3–5), `reward` (the reward network and its training), `config` and `predictor`
(`MedirlPredictor`), `evaluation` (the paper's Sec. V measures).

Units: metres, seconds; world frame z-up.
"""

from baselines.medirl.config import (
    GOAL_EXITS,
    GRID_REGIONS,
    ONLINE_FEATURES,
    GoalExit,
    GridRegion,
    MedirlConfig,
    OnlineFeatures,
)
from baselines.medirl.evaluation import distance_fraction, forecast_dtw_cost
from baselines.medirl.feature_maps import (
    N_FEATURES,
    detour_feature,
    fit_desired_velocity,
    kernel_map,
)
from baselines.medirl.mdp import (
    ACTIONS,
    Grid,
    expected_svf,
    expert_svf,
    reach_grid,
    soft_policy,
    soft_value_iteration,
    svf_steps,
)
from baselines.medirl.predictor import MedirlPredictor
from baselines.medirl.reward import reward_forward

__all__ = [
    "ACTIONS",
    "GOAL_EXITS",
    "GRID_REGIONS",
    "N_FEATURES",
    "ONLINE_FEATURES",
    "GoalExit",
    "Grid",
    "GridRegion",
    "MedirlConfig",
    "MedirlPredictor",
    "OnlineFeatures",
    "detour_feature",
    "distance_fraction",
    "expected_svf",
    "expert_svf",
    "fit_desired_velocity",
    "forecast_dtw_cost",
    "kernel_map",
    "reach_grid",
    "reward_forward",
    "soft_policy",
    "soft_value_iteration",
    "svf_steps",
]
