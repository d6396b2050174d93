# PPO baseline (SB3's PPO) with n_contexts times the per-context batch of DnC, as the TRPO baseline.
# As the TRPO baseline: N * B steps per update (n_steps * n_envs = 4 * B), the same total timesteps as DnC
# (4 * B * iterations), policy (150, 100, 50); PPO's settings as DnC-PPO's learners (docs/training.rst,
# "PPO learners"): learning rate 3e-4, 10 epochs, clip range 0.2, minibatches of 1000 states, so that both
# take the same number of minibatch steps of the same size per iteration.
# batched_env (the project's train.py): the task's slots are one VecEnv stepped by MuJoCo's threads.

# B = 30000 per context, 1000 iterations
Picking-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 120000000
  normalize: true
  n_steps: 15000
  batch_size: 1000
  learning_rate: 3.0e-4
  n_epochs: 10
  clip_range: 0.2
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 30000 per context, 1000 iterations
Lobbing-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 120000000
  normalize: true
  n_steps: 15000
  batch_size: 1000
  learning_rate: 3.0e-4
  n_epochs: 10
  clip_range: 0.2
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 30000 per context, 750 iterations
Catching-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 90000000
  normalize: true
  n_steps: 15000
  batch_size: 1000
  learning_rate: 3.0e-4
  n_epochs: 10
  clip_range: 0.2
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 50000 per context, 750 iterations
AntPosition-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 150000000
  normalize: true
  n_steps: 25000
  batch_size: 1000
  learning_rate: 3.0e-4
  n_epochs: 10
  clip_range: 0.2
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 50000 per context, 1000 iterations
Stairs-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 200000000
  normalize: true
  n_steps: 25000
  batch_size: 1000
  learning_rate: 3.0e-4
  n_epochs: 10
  clip_range: 0.2
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# Any other Gymnasium env (Box or Dict observations: AutoPolicy picks MlpPolicy or MultiInputPolicy); 2048 steps per iteration, minibatches of 64 (SB3's PPO default)
default:
  policy: sb3_dnc.zoo.AutoPolicy
  n_envs: 8
  n_timesteps: 1000000
  normalize: true
  n_steps: 256
  batch_size: 64
  learning_rate: 3.0e-4
  n_epochs: 10
  clip_range: 0.2
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"
