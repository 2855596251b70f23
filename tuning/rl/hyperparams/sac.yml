# SAC on scara-gym's envs, in RL Zoo's format (see ppo.yml): a short warm-up, one gradient step per env step.
ScaraFuzzyIPDTune-v0: &oneshot
  n_timesteps: 20000
  n_envs: 2
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 100000
  learning_starts: 200
  batch_size: 128
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.ReLU)"
  normalize: false

# gain scheduler: a longer warm-up (episodes of 100 decisions), rewards normalised
ScaraFuzzyIPD-v0:
  <<: *oneshot
  learning_starts: 1000
  normalize: "dict(norm_obs=False, norm_reward=True)"

# gain scheduler v1: the same warm-up as v0 (uniform random rate commands: a random walk of the constants);
# the reward is already scaled (no VecNormalize)
ScaraFuzzyIPD-v1:
  <<: *oneshot
  learning_starts: 1000

# gain scheduler v2, the residual scheduler of benchmarks/rl_scheduling.py (--start optuna --start-ratio 2
# --reward-baseline start, with max_step 0.015): rewards are small differences from the start (holding it returns
# 0), next to which SAC's automatic entropy bonus made the policy drift to the box's edges (20k steps: 0.50 and
# 0.43 against a start of 0.73 with ent_coef auto / 1e-4); a fixed tiny entropy coefficient and a short
# warm-up of uniform rate commands do not. gamma 0.9 (40 decisions, a dense advantage reward) at max_step 0.015
# beats the start on 3 seeds at 20k steps (0.757 / 0.756 / 0.752 from 0.733; gamma 0.99: 0.747 / 0.728 / 0.715;
# gamma 0.9 at max_step 0.02 or 0.01: one seed of three below the start; README, gain scheduling)
ScaraFuzzyIPD-v2:
  <<: *oneshot
  learning_starts: 200
  gamma: 0.9
  ent_coef: !!float 1e-5

default: *oneshot
