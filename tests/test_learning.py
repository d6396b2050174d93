"""Learning is real: the central policy improves, and the penalty keeps the local policies together."""

import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_dnc import DnC
from tests.point_env import PointGoalEnv

SMALL = dict(n_steps=200, n_partition_samples=1000, local_kwargs=dict(target_kl=0.05, n_critic_updates=5),
             policy_kwargs=dict(net_arch=[64, 64]), seed=0)


def central_returns_before_and_after(settings: dict, iterations: int) -> tuple[float, float]:
    """The central policy's mean return on the full goal distribution before and after ``iterations`` of DnC."""
    model = DnC("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0), distillation_period=4, **settings)
    eval_env = make_vec_env(PointGoalEnv, n_envs=1, seed=123)  # the full goal distribution, no contexts
    before, _ = evaluate_policy(model, eval_env, n_eval_episodes=30, deterministic=True)
    model.learn(4 * 200 * iterations)
    after, _ = evaluate_policy(model, eval_env, n_eval_episodes=30, deterministic=True)
    return before, after


def test_central_policy_return_improves():
    before, after = central_returns_before_and_after(SMALL, iterations=12)
    # standing still scores -20 (distance 1 for 20 steps); reaching the goal at full speed scores about -5.5
    assert before < -18
    assert after > -12


def mean_pairwise_kl(model) -> float:
    """Mean over i != j of E_{D_i} KL(pi_i || pi_j), from the Gaussians' means and stds by hand."""
    states = [th.as_tensor(learner.rollout_buffer.observations.reshape(-1, 4)) for learner in model.learners]
    total, count = 0.0, 0
    with th.no_grad():
        for i, pi in enumerate(model.local_policies):
            for j, pj in enumerate(model.local_policies):
                if i == j:
                    continue
                mu_i = pi.get_distribution(states[i]).distribution.mean
                mu_j = pj.get_distribution(states[i]).distribution.mean
                s_i, s_j = pi.log_std.exp(), pj.log_std.exp()
                kl = th.log(s_j / s_i) + (s_i**2 + (mu_i - mu_j) ** 2) / (2 * s_j**2) - 0.5
                total += kl.sum(-1).mean().item()
                count += 1
    return total / count


def test_larger_penalty_gives_smaller_pairwise_kl():
    divergences = {}
    for alpha in (0.0, 5.0):
        env = make_vec_env(PointGoalEnv, n_envs=4, seed=0)
        model = DnC("MlpPolicy", env, variant="no_distillation", penalty=alpha, **SMALL)
        model.learn(4 * 200 * 6)
        divergences[alpha] = mean_pairwise_kl(model)
    assert divergences[0.0] > 0.2  # unconstrained locals drift apart on this task
    assert divergences[5.0] < 0.3 * divergences[0.0]
    assert np.isfinite(list(divergences.values())).all()
