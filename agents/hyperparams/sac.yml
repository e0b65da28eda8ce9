# SAC hyperparameters keyed by env id, in RL Baselines3 Zoo's form (the form of ppo.yml, which
# explains the budget, the action repeat and the bauv: section): the zoo trains from this file
# as it is,
#
#   python -m rl_zoo3.train --algo sac --env BAUV-Lemniscate-v0 --gym-packages bauv_env \
#       -conf agents/hyperparams/sac.yml
#
# and `train.py train --agent sac` reads it (agents/hyperparams/__init__.py, algo="sac";
# `--hyperparams FILE` takes a file of this form). An env id's entry holds only keys the zoo
# knows: n_timesteps (decisions), policy, n_envs, normalize, env_kwargs, env_wrapper, and SAC's
# constructor arguments; `bauv:` holds this project's own run settings.
#
# The choices, for a 2-core CPU where the gradient steps, not the simulator, cost the time
# (measured: one update of batch 256 on [128, 128] takes 15-40 ms here, a control step of the
# native vector env ~30 us):
# - the task's settings as PPO's: action repeat k = 4 (a decision every 0.2 s), max_error 3 m
#   and 0.5 m start offsets in training only, the same mix of starts and currents (bauv:);
# - gamma 0.98 per decision: PPO's 10 s horizon at the same decision period;
# - observations normalised, rewards not. SB3's off-policy algorithms store raw transitions
#   and normalise each sampled batch with the statistics of the moment: a reward scale that
#   moves (VecNormalize's running return std) would move every Q-target already learnt, and
#   SAC's automatic temperature (ent_coef: auto) already adapts the entropy bonus to the
#   reward scale. The reward is bounded, in [-0.1, 1] per control step (bauv_env.reward; a
#   decision sums 4), so Q-values stay within [-20, 200] at gamma 0.98: a sound raw scale;
# - batch_size 256, tau 0.005, learning_rate 3e-4 constant, ent_coef auto: the SB3 / zoo
#   defaults for continuous control;
# - n_envs 16, train_freq 1, gradient_steps 2: two updates per 16 decisions (an update-to-data
#   ratio of 1/8). One update per decision (the zoo's single-env default) would make a run
#   8 times slower in wall-clock time here; with a cheap simulator, more data per update is
#   the better use of two cores;
# - buffer_size 300,000 decisions (1.2 M control steps, the whole default run; ~80 MB at 30
#   observation entries) and learning_starts 10,000 decisions of uniform random actions (40 k
#   control steps) before the first update: the zoo's usual warm-up for SAC;
# - net_arch [128, 128] for the actor and each of the two critics: PPO's width, which learns
#   this 30-input, 4-output task, and about 1.3x faster updates here than the zoo's [256, 256].
#
# Budget: n_timesteps 250,000 decisions = 1 M control steps (train.py --total-timesteps counts
# control steps). Measured here: 756 control steps/s over a 300 k-step run (PPO: 3,665/s), on
# the 2 cores shared with three other training processes. SB3's off-policy runs end on a whole vector step (train_freq * n_envs
# decisions = 64 control steps here): a budget is rounded up to the next multiple of that.
BAUV-Lemniscate-v0: &lemniscate
  n_timesteps: 250000           # decisions = 1 M control steps: ~22 min on 2 shared cores
  policy: MlpPolicy
  n_envs: 16
  normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
  env_kwargs: {random_offset: 0.5, max_error: 3.0}
  env_wrapper:
    - bauv_env.wrappers.ActionRepeat: {k: 4}   # the action repeat: decide every 4 control steps
  learning_rate: !!float 3e-4
  buffer_size: 300000           # decisions (transitions), summed over the envs
  learning_starts: 10000        # decisions of uniform random actions before the first update
  batch_size: 256
  tau: 0.005
  gamma: 0.98                   # per decision: a 10 s horizon, as PPO's
  train_freq: 1                 # vector steps (16 decisions) between updates
  gradient_steps: 2             # updates each time: 1 per 8 decisions
  ent_coef: auto
  target_entropy: auto          # -4, minus the action size
  policy_kwargs: {net_arch: [128, 128]}
BAUV-LemniscateCurrent-v0: *lemniscate
# Untuned: the lemniscate settings, evaluated on the env's own ids (bauv: below).
BAUV-Helix-v0: *lemniscate
BAUV-HelixCurrent-v0: *lemniscate
BAUV-Step-v0: *lemniscate
BAUV-Lawnmower-v0: *lemniscate
BAUV-LawnmowerCurrent-v0: *lemniscate
BAUV-ReferenceMix-v0: *lemniscate
BAUV-ReferenceMixCurrent-v0: *lemniscate

# This project's own keys, per env id (agents/hyperparams/__init__.py: section_keys()), as in
# ppo.yml; the zoo never reads them.
bauv:
  BAUV-Lemniscate-v0: &lemniscate_run
    vec_env: native
    env_mix:
      - {start: on_reference}
      - {start: on_reference, current: gauss-markov}
      - {}
      - {current: gauss-markov}
    eval_freq: 100000           # control steps: 10 curve rows in the default run
    n_eval_seeds: 2
    eval_env_ids: [BAUV-Lemniscate-v0, BAUV-LemniscateCurrent-v0]
  BAUV-LemniscateCurrent-v0: *lemniscate_run
  BAUV-Helix-v0: &helix_run
    <<: *lemniscate_run
    eval_env_ids: [BAUV-Helix-v0, BAUV-HelixCurrent-v0]
  BAUV-HelixCurrent-v0: *helix_run
  BAUV-Step-v0:
    <<: *lemniscate_run
    env_mix: [{start: on_reference}, {}]
    eval_env_ids: [BAUV-Step-v0]
  BAUV-Lawnmower-v0: &lawnmower_run
    <<: *lemniscate_run
    eval_env_ids: [BAUV-Lawnmower-v0, BAUV-LawnmowerCurrent-v0]
  BAUV-LawnmowerCurrent-v0: *lawnmower_run
  BAUV-ReferenceMix-v0: &mix_run
    <<: *lemniscate_run
    eval_env_ids: [BAUV-ReferenceMix-v0, BAUV-ReferenceMixCurrent-v0]
  BAUV-ReferenceMixCurrent-v0: *mix_run
