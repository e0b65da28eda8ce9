# Residual PPO (agents/residual.py, `train.py train --agent residual-ppo`): what a residual run
# changes in ppo.yml's entry of its env id (every env id alike). Its base agent and authority are
# the --base and --authority flags (default ff-inverse-dynamics, 0.05 of each channel's capacity).
#
# Why they differ from PPO's: pilot runs at 1 M env steps (docs/learned.md, "Residual": with
# PPO's settings the residual tracked worse than its base agent; with these, better).
# - no effort or smoothness terms: they weigh the whole action, the base agent's included,
#   which the residual cannot lower without tracking worse;
# - a sharper tracking term, exp(-|e| / 5 cm): the residual's job is the last centimetres;
# - every episode starts on the reference (small offsets): from rest the fins saturate and no
#   residual can help, yet that catch-up would dominate the returns' variance.
env_kwargs:
  random_offset: 0.1            # m
  max_error: 3.0                # m, as PPO's
  reward: {error_scale: 0.05, effort: 0.0, smoothness: 0.0}
env_mix:
  - {start: on_reference}
  - {start: on_reference, current: gauss-markov}
