# PPO hyperparameters keyed by env id, in RL Baselines3 Zoo's form: the zoo trains from this file
# as it is,
#
#   python -m rl_zoo3.train --algo ppo --env BAUV-Lemniscate-v0 --gym-packages bauv_env \
#       -conf agents/hyperparams/ppo.yml
#
# and `train.py train` reads the same file (agents/hyperparams/__init__.py; `--hyperparams FILE`
# takes a file of this form, or of the older flat form with total_timesteps and action_repeat).
#
# - An env id's entry holds only keys the zoo knows: n_timesteps, policy, n_envs, normalize,
#   env_kwargs, env_wrapper, and PPO's constructor arguments (passed to PPO as they are).
# - `bauv:` holds this project's own run settings per env id (the native vector env, the mix of
#   training envs, the evaluation during training). The zoo reads only the entry of the env id
#   it trains, so it never reads this section: a zoo run trains n_envs copies of the env id as
#   it is (no mix, its DummyVecEnv) and evaluates with the zoo's own settings.
#
# Budget. n_timesteps counts what SB3 and the zoo count: steps of the wrapped env, i.e. decisions
# (summed over the envs). Each decision is held for k control steps (dt = 0.05 s) by the
# env_wrapper, so the project's total_timesteps (train.py --total-timesteps) is n_timesteps * k
# control steps: 1.25 M decisions = 5 M control steps here. The zoo's -n counts decisions too.
# SB3 trains in whole rollouts (n_steps * n_envs decisions = 4096 here, 16384 control steps), so
# a budget is rounded UP to whole rollouts: 5 M control steps run as 306 rollouts, 5,013,504.
# eval_freq counts control steps.
#
# What made PPO learn this task at all (see the PPO section of the report):
# - action repeat k = 4: the policy decides every 0.2 s. At 20 Hz nothing was learnt in 1.5 M
#   steps (one action's effect on the slow hull drowns in the noise of the others).
# - max_error: 3 m in training only: an episode that loses the path ends, so that the data
#   stay near the path and leaving it costs the rest of the episode's reward. Without it
#   (the env's 20 m) nothing was learnt in 4 M steps. (The zoo evaluates with the training
#   env_kwargs unless given --eval-env-kwargs; train.py evaluates without them.)
# - half the training envs start on the reference, half at rest (the evaluation start), with
#   0.5 m random offsets; half of each with the Gauss-Markov current, so that one policy is
#   trained for both lemniscate envs and its current inputs are never out of distribution
#   (bauv: env_mix, which the zoo does not apply).
BAUV-Lemniscate-v0: &lemniscate
  n_timesteps: 1250000          # decisions = 5 M control steps: ~8 min alone on one core here
  policy: MlpPolicy
  n_envs: 32
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  env_kwargs: {random_offset: 0.5, max_error: 3.0}
  env_wrapper:
    - bauv_env.wrappers.ActionRepeat: {k: 4}   # the action repeat: decide every 4 control steps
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
BAUV-LemniscateCurrent-v0: *lemniscate
# Untuned: the lemniscate settings, evaluated on the env's own id (bauv: below).
BAUV-Helix-v0: *lemniscate
BAUV-HelixCurrent-v0: *lemniscate
BAUV-Step-v0: *lemniscate
# Any reference: a figure-eight, helix, circle or random smooth path drawn per episode
# (bauv_env.reference_mix); the default training task of `train.py compare` (make run).
BAUV-ReferenceMix-v0: *lemniscate
BAUV-ReferenceMixCurrent-v0: *lemniscate
# The held-out survey pattern (never in the mix): evaluated on, trained on only if asked.
BAUV-Lawnmower-v0: *lemniscate
BAUV-LawnmowerCurrent-v0: *lemniscate

# This project's own keys, per env id (agents/hyperparams/__init__.py: section_keys()); the zoo
# never reads them. A new env id needs an entry above (e.g. `BAUV-New-v0: *lemniscate`) and,
# for train.py, one here (eval_freq at least).
bauv:
  BAUV-Lemniscate-v0: &lemniscate_run
    vec_env: native             # measured fastest on 2 cores (benchmarks/bench_ppo.py)
    env_mix:
      - {start: on_reference}
      - {start: on_reference, current: gauss-markov}
      - {}
      - {current: gauss-markov}
    eval_freq: 500000           # control steps
    n_eval_seeds: 2
    eval_env_ids: [BAUV-Lemniscate-v0, BAUV-LemniscateCurrent-v0]
  BAUV-LemniscateCurrent-v0: *lemniscate_run
  BAUV-Helix-v0:
    <<: *lemniscate_run
    eval_env_ids: [BAUV-Helix-v0, BAUV-HelixCurrent-v0]
  BAUV-HelixCurrent-v0:
    <<: *lemniscate_run
    eval_env_ids: [BAUV-Helix-v0, BAUV-HelixCurrent-v0]
  BAUV-Step-v0:
    <<: *lemniscate_run
    env_mix: [{start: on_reference}, {}]
    eval_env_ids: [BAUV-Step-v0]
  # the learning curve on held-out seeds of the mix itself: the lawnmower stays unseen
  BAUV-ReferenceMix-v0: &mix_run
    <<: *lemniscate_run
    eval_env_ids: [BAUV-ReferenceMix-v0, BAUV-ReferenceMixCurrent-v0]
  BAUV-ReferenceMixCurrent-v0: *mix_run
  BAUV-Lawnmower-v0: &lawnmower_run
    <<: *lemniscate_run
    eval_env_ids: [BAUV-Lawnmower-v0, BAUV-LawnmowerCurrent-v0]
  BAUV-LawnmowerCurrent-v0: *lawnmower_run
