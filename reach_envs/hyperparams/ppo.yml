# RL Baselines3 Zoo hyperparameters of PPO for every reach-envs id (docs/rl_zoo.md).
# The values of `reach-envs train --predictor none` (baselines.rl.algos.DEFAULT_HYPERPARAMS;
# RecurrentPPO: PPO's), not tuned with the Zoo's optimizer. The Dict ids are flattened by
# their env_kwargs; the Flat ids are flat already (the same observation).
default: &defaults
  policy: MlpPolicy
  n_timesteps: !!float 2e5
  n_steps: 512
  batch_size: 128
  ent_coef: 0.01
  gamma: 0.99
ReachEnvs/SortBins-v0:
  <<: *defaults
  env_kwargs:
    flatten: true
ReachEnvs/Grid2x2-v0:
  <<: *defaults
  env_kwargs:
    flatten: true
ReachEnvs/Grid3x3-v0:
  <<: *defaults
  env_kwargs:
    flatten: true
ReachEnvs/HintGrid-v0:
  <<: *defaults
  env_kwargs:
    flatten: true
ReachEnvs/Handover-v0:
  <<: *defaults
  env_kwargs:
    flatten: true
ReachEnvs/Assembly-v0:
  <<: *defaults
  env_kwargs:
    flatten: true
ReachEnvs/SortBinsFlat-v0:
  <<: *defaults
ReachEnvs/Grid2x2Flat-v0:
  <<: *defaults
ReachEnvs/Grid3x3Flat-v0:
  <<: *defaults
ReachEnvs/HintGridFlat-v0:
  <<: *defaults
ReachEnvs/HandoverFlat-v0:
  <<: *defaults
ReachEnvs/AssemblyFlat-v0:
  <<: *defaults
