# The TRPO baseline as the authors' released code ran it: the `authors` configuration of
# sb3_dnc.configurations applied to the trpo entries (derived from sb3_dnc/hyperparams/dnc.yml; a test checks
# that every entry here is exactly that, via sb3_dnc.configurations.hyperparameter_entry). Train with
#   python train.py --algo trpo --env Picking-v0 --conf-file sb3_dnc/hyperparams/authors/trpo.yml
# What differs from the paper's trpo entries, and why, is in docs/algorithm.rst ("The paper and the authors'
# code"): rllab's cg_max_steps and line_search_max_iter (10 and 15), gae_lambda 1, no VecNormalize, min_std 0.01, gamma 1 on
# Picking (the pick script), env_kwargs horizon (the episode's last step ends it) and env_wrapper
# TimeFeatureWrapper (the critic sees the time left, as rllab's baseline's time features). The trust region's KL
# stays sb3-contrib's KL(new || old): its TRPO has no option for rllab's direction.

Picking-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 120000000
  normalize: false
  n_steps: 15000
  target_kl: 0.01
  batch_size: 1024
  n_critic_updates: 10
  gamma: 1.0
  gae_lambda: 1.0
  policy_kwargs: dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)
  cg_max_steps: 10
  line_search_max_iter: 15
  env_kwargs: {horizon: 50}
  env_wrapper: sb3_contrib.common.wrappers.TimeFeatureWrapper

Lobbing-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 120000000
  normalize: false
  n_steps: 15000
  target_kl: 0.02
  batch_size: 1024
  n_critic_updates: 10
  gamma: 0.99
  gae_lambda: 1.0
  policy_kwargs: dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)
  cg_max_steps: 10
  line_search_max_iter: 15
  env_kwargs: {horizon: 50}
  env_wrapper: sb3_contrib.common.wrappers.TimeFeatureWrapper

Catching-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 90000000
  normalize: false
  n_steps: 15000
  target_kl: 0.02
  batch_size: 1024
  n_critic_updates: 10
  gamma: 0.99
  gae_lambda: 1.0
  policy_kwargs: dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)
  cg_max_steps: 10
  line_search_max_iter: 15
  env_kwargs: {horizon: 100}
  env_wrapper: sb3_contrib.common.wrappers.TimeFeatureWrapper

AntPosition-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 150000000
  normalize: false
  n_steps: 25000
  target_kl: 0.01
  batch_size: 1024
  n_critic_updates: 10
  gamma: 0.99
  gae_lambda: 1.0
  policy_kwargs: dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)
  cg_max_steps: 10
  line_search_max_iter: 15
  env_kwargs: {horizon: 200}
  env_wrapper: sb3_contrib.common.wrappers.TimeFeatureWrapper

Stairs-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 200000000
  normalize: false
  n_steps: 25000
  target_kl: 0.02
  batch_size: 1024
  n_critic_updates: 10
  gamma: 0.99
  gae_lambda: 1.0
  policy_kwargs: dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)
  cg_max_steps: 10
  line_search_max_iter: 15
  env_kwargs: {horizon: 1000}
  env_wrapper: sb3_contrib.common.wrappers.TimeFeatureWrapper

default: {policy: sb3_dnc.zoo.AutoPolicy, n_envs: 8, n_timesteps: 1000000, normalize: false, n_steps: 800, target_kl: 0.02, n_critic_updates: 10, gamma: 0.99,
  gae_lambda: 1.0, policy_kwargs: 'dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)', cg_max_steps: 10, line_search_max_iter: 15}
