# PPO hyperparameters keyed by env id (RL Zoo style). `train.py train --hyperparams FILE` takes a
# file of the same form; agents/hyperparams/__init__.py (PPO_KEYS, RUN_KEYS) lists the keys.
# total_timesteps and eval_freq count control steps (dt = 0.05 s), whatever the action repeat.
#
# What made PPO learn this task at all (see the PPO section of the report):
# - action_repeat: 4: the policy decides every 0.2 s. At 20 Hz nothing was learnt in 1.5 M
#   steps (one action's effect on the slow hull drowns in the noise of the others).
# - max_error: 3 m in training only: an episode that loses the path ends, so that the data
#   stay near the path and leaving it costs the rest of the episode's reward. Without it
#   (the env's 20 m) nothing was learnt in 4 M steps.
# - half the training envs start on the reference, half at rest (the evaluation start), with
#   0.5 m random offsets; half of each with the Gauss-Markov current, so that one policy is
#   trained for both lemniscate envs and its current inputs are never out of distribution.
BAUV-Lemniscate-v0: &lemniscate
  total_timesteps: 5000000      # control steps: ~8 min alone on one core of this machine
  n_envs: 32
  vec_env: native               # measured fastest on 2 cores (benchmarks/bench_ppo.py)
  action_repeat: 4
  policy: MlpPolicy
  n_steps: 128                  # decisions per env per update: 4096 per update
  batch_size: 512
  n_epochs: 5
  learning_rate: lin_5e-4       # linear decay to 0: precise tracking at the end (ITAE)
  gamma: 0.98                   # per decision: a 10 s horizon
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: [128, 128], log_std_init: -1.0}
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  env_kwargs: {random_offset: 0.5, max_error: 3.0}
  env_mix:
    - {start: on_reference}
    - {start: on_reference, current: gauss-markov}
    - {}
    - {current: gauss-markov}
  eval_freq: 500000
  n_eval_seeds: 2
  eval_env_ids: [BAUV-Lemniscate-v0, BAUV-LemniscateCurrent-v0]
BAUV-LemniscateCurrent-v0: *lemniscate
# Untuned: the lemniscate settings, evaluated on the env's own id.
BAUV-Helix-v0:
  <<: *lemniscate
  eval_env_ids: [BAUV-Helix-v0, BAUV-HelixCurrent-v0]
BAUV-HelixCurrent-v0:
  <<: *lemniscate
  eval_env_ids: [BAUV-Helix-v0, BAUV-HelixCurrent-v0]
BAUV-Step-v0:
  <<: *lemniscate
  env_mix: [{start: on_reference}, {}]
  eval_env_ids: [BAUV-Step-v0]
