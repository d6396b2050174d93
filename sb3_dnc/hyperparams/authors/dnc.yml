# DnC as the authors' released code ran it (github dibyaghosh/dnc): the `authors` configuration of
# sb3_dnc.configurations applied to sb3_dnc/hyperparams/dnc.yml (a test checks that every entry here is exactly
# that, via sb3_dnc.configurations.hyperparameter_entry). Train with
#   python train.py --algo dnc --env Picking-v0 --conf-file sb3_dnc/hyperparams/authors/dnc.yml
# What differs from dnc.yml, and why, is in docs/algorithm.rst ("The paper and the authors' code"):
# central_rl (the central policy's own TRPO step every iteration on whole episodes of the unrestricted task: at
# least one context's batch per slot, then to the end of the episode under way, T - 1 more steps of every slot; so
# n_timesteps keeps the paper's iterations: 8 x (n_steps + n_steps / 4 + T - 1) per iteration), distillation_kwargs'
# first_distillation (the first full distillation and reset after iteration 1), penalty_form (their kl_on_others;
# the penalty is dnc.yml's 0.1 in its units, 0.1 x 0.375), local_kwargs' kl_direction (rllab's KL(old || new)),
# cg_max_steps and line_search_max_iter (rllab's 10 and 15), gae_lambda 1, no VecNormalize, min_std 0.01, gamma 1 on Picking (the pick script), and
# env_kwargs horizon (the episode's last step ends it: no value is bootstrapped after it), and env_wrapper
# TimeFeatureWrapper (the critics see the time left, as rllab's baseline's time features).

Picking-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 150392000
  normalize: false
  n_contexts: 4
  distillation_kwargs: {between_distillations: authors, first_distillation: authors}
  penalty: 0.0375
  distillation_period: 100
  n_partition_samples: 10000
  n_steps: 15000
  local_kwargs: {target_kl: 0.01, batch_size: 1024, n_critic_updates: 10, cg_max_steps: 10, line_search_max_iter: 15, kl_direction: old_new}
  gamma: 1.0
  gae_lambda: 1.0
  policy_kwargs: dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)
  central_rl: true
  penalty_form: authors
  env_kwargs: {horizon: 50}
  env_wrapper: sb3_contrib.common.wrappers.TimeFeatureWrapper

Lobbing-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 150392000
  normalize: false
  n_contexts: 4
  distillation_kwargs: {between_distillations: authors, first_distillation: authors}
  penalty: 0.0375
  distillation_period: 100
  n_partition_samples: 10000
  n_steps: 15000
  local_kwargs: {target_kl: 0.02, batch_size: 1024, n_critic_updates: 10, cg_max_steps: 10, line_search_max_iter: 15, kl_direction: old_new}
  gamma: 0.99
  gae_lambda: 1.0
  policy_kwargs: dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)
  central_rl: true
  penalty_form: authors
  env_kwargs: {horizon: 50}
  env_wrapper: sb3_contrib.common.wrappers.TimeFeatureWrapper

Catching-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 113094000
  normalize: false
  n_contexts: 4
  distillation_kwargs: {between_distillations: authors, first_distillation: authors}
  penalty: 0.0375
  distillation_period: 100
  n_partition_samples: 10000
  n_steps: 15000
  local_kwargs: {target_kl: 0.02, batch_size: 1024, n_critic_updates: 10, cg_max_steps: 10, line_search_max_iter: 15, kl_direction: old_new}
  gamma: 0.99
  gae_lambda: 1.0
  policy_kwargs: dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)
  central_rl: true
  penalty_form: authors
  env_kwargs: {horizon: 100}
  env_wrapper: sb3_contrib.common.wrappers.TimeFeatureWrapper

AntPosition-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 188694000
  normalize: false
  n_contexts: 4
  distillation_kwargs: {between_distillations: authors, first_distillation: authors}
  penalty: 0.0375
  distillation_period: 50
  n_partition_samples: 10000
  n_steps: 25000
  local_kwargs: {target_kl: 0.01, batch_size: 1024, n_critic_updates: 10, cg_max_steps: 10, line_search_max_iter: 15, kl_direction: old_new}
  gamma: 0.99
  gae_lambda: 1.0
  policy_kwargs: dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)
  central_rl: true
  penalty_form: authors
  env_kwargs: {horizon: 200}
  env_wrapper: sb3_contrib.common.wrappers.TimeFeatureWrapper

Stairs-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 257992000
  normalize: false
  n_contexts: 4
  distillation_kwargs: {between_distillations: authors, first_distillation: authors}
  penalty: 0.0375
  distillation_period: 100
  n_partition_samples: 10000
  n_steps: 25000
  local_kwargs: {target_kl: 0.02, batch_size: 1024, n_critic_updates: 10, cg_max_steps: 10, line_search_max_iter: 15, kl_direction: old_new}
  gamma: 0.99
  gae_lambda: 1.0
  policy_kwargs: dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)
  central_rl: true
  penalty_form: authors
  env_kwargs: {horizon: 1000}
  env_wrapper: sb3_contrib.common.wrappers.TimeFeatureWrapper

default:
  policy: sb3_dnc.zoo.AutoPolicy
  n_envs: 8
  n_timesteps: 1248000
  normalize: false
  n_contexts: 4
  penalty: 0.0375
  distillation_period: 8
  n_partition_samples: 2000
  n_steps: 800
  local_kwargs: {target_kl: 0.02, n_critic_updates: 10, cg_max_steps: 10, line_search_max_iter: 15, kl_direction: old_new}
  gamma: 0.99
  gae_lambda: 1.0
  policy_kwargs: dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0, min_std=0.01)
  distillation_kwargs: {between_distillations: authors, first_distillation: authors}
  central_rl: true
  penalty_form: authors
