"""Divide-and-Conquer Reinforcement Learning (Ghosh et al., ICLR 2018) as an SB3 on-policy algorithm."""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, PyTorchObs, RolloutBufferSamples, Schedule
from stable_baselines3.common.utils import obs_as_tensor, safe_mean
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from sb3_dnc.dnc.context_logger import ContextLogger
from sb3_dnc.dnc.contexts import (
    ContextPartition,
    FeatureSpec,
    PartitionSpec,
    build_partition,
    find_restriction,
    restrict_to_contexts,
)
from sb3_dnc.dnc.distillation import Distiller, first_reset, get_schedule, reset_actor
from sb3_dnc.dnc.ensemble import LocalEnsemble
from sb3_dnc.dnc.learners import LEARNER_ARGUMENTS, LocalAlgorithm, get_local_algorithm
from sb3_dnc.dnc.local_learner import LocalLearner
from sb3_dnc.dnc.observations import index_observations, stack_observations
from sb3_dnc.dnc.penalty import Iteration, pairwise_kl_matrix
from sb3_dnc.dnc.policies import CnnPolicy, MlpPolicy, MultiInputPolicy
from sb3_dnc.dnc.stacked import RolloutOutputs, StackedCritics, StackedPolicies, forward_each, stackable
from sb3_dnc.dnc.variants import DEFAULT_VARIANT, Variant, get_variant
from sb3_dnc.dnc.vec_env_factory import make_env_vec_env

SelfDnC = TypeVar("SelfDnC", bound="DnC")

PAPER_NET_ARCH = [150, 100, 50]  # Appendix A: mean network with hidden layers 150, 100, 50
#: fewer full distillations than this in one learn() call and DnC warns (see DnC.learn)
MIN_DISTILLATIONS = 3


def central_rollout_steps(n_steps: int, n_contexts: int) -> int:
    """Default steps per slot of the central policy's own rollouts: one context's batch over every slot."""
    return max(1, n_steps // n_contexts)


class DnC(OnPolicyAlgorithm):
    """
    Divide-and-Conquer Reinforcement Learning (DnC).

    Paper: https://arxiv.org/abs/1711.09874 (Ghosh, Singh, Rajeswaran, Kumar, Levine, ICLR 2018)

    The initial states are partitioned into contexts; one learner per context (TRPO as in the paper, or PPO)
    collects its own trajectories and optimizes its local policy with a KL penalty towards the other local
    policies (Eq. 5);
    every ``distillation_period`` iterations the local policies are distilled into the central policy (Eq. 6)
    and the local actors are reset to it. ``predict`` acts with the central policy, which needs no context.

    ``DnC("Picking-v0")`` (an env id, or an Env, as the only positional argument) is the same as
    ``DnC("MlpPolicy", "Picking-v0")``, and ``learn()`` without a budget trains a project task for its shipped
    budget (``n_timesteps`` of ``sb3_dnc/hyperparams/dnc.yml``).

    :param policy: the policy model (MlpPolicy, MultiInputPolicy, CnnPolicy), or the env when given alone
    :param env: the environment: an id or an Env with a spec (DnC makes ``n_contexts * n_envs_per_context``
        slots: for the project's tasks one VecEnv stepped by MuJoCo's threads, ``dnc_envs.make_batched_vec_env``;
        for other ids a DummyVecEnv), or a VecEnv whose ``n_envs`` is a multiple of ``n_contexts`` (slots are tied
        to contexts in consecutive blocks), possibly under VecNormalize, used as given
    :param n_contexts: number of contexts (local policies)
    :param penalty: the penalty coefficient alpha (>= 0)
    :param distillation_period: R, iterations between distillations (and resets) of the local policies
    :param variant: "dnc", "centralized", "distral", "unconstrained" or "no_distillation" (paper, Section 5);
        None: the class's ``default_variant``
    :param local_algorithm: the learner of each context: "trpo" (the paper's, :class:`PenalizedTRPO`), "ppo"
        (:class:`PenalizedPPO`) or a :class:`~sb3_dnc.dnc.local_learner.LocalLearner` subclass; None: the class's
        ``default_local_algorithm``
    :param local_kwargs: the learner's own hyperparameters (PPO's ``n_epochs``, ``clip_range``, ``ent_coef``,
        ``penalty_fraction``, ...); those DnC sets itself (``n_steps``, ``gamma``, ``learning_rate``, ...) are
        DnC's arguments
    :param distillation_schedule: "paper" (Algorithm 1: the central policy is trained every R iterations only,
        and the reset copies it whole) or "authors" (the authors' code: also one distillation epoch on the
        current iteration's states after every other iteration, and the reset keeps each local log-std)
    :param reset_schedule: when the full distillations and resets fall: "paper" (after iterations R, 2R, ...,
        Algorithm 1) or "authors" (after iterations 1, R + 1, 2R + 1, ...: the authors' ``itr % R == 0`` from
        ``itr = 0``, so the local policies start from the central policy's first distillation)
    :param penalty_form: the pairwise penalty's form: "paper" (Eq. 5) or "authors" (their code's ``kl_on_others``:
        alpha times the mean over the other contexts of the symmetrised KL on their states; with 4 equal contexts
        Eq. 5 at alpha is about this form at 0.375 alpha). Only the pairwise variants take "authors"
    :param central_rl: also train the central policy by RL, as the authors' code does: after the local updates
        and the distillation of every iteration, the central policy collects its own rollouts on the
        unrestricted task (every slot, episodes started anew) and takes one step of the local learner's
        algorithm on them, at the same step size. Those samples count in ``num_timesteps``
    :param central_n_steps: steps per slot of the central policy's rollouts with ``central_rl`` (None:
        ``n_steps // n_contexts``, one context's batch, as the authors' central sampler)
    :param partition: None for k-means on ``context_features``; "grid" for the manual 2 x 2 grid the env declares
        (``context_grid``); a :class:`ContextPartition`; or a callable from observations to context ids
    :param context_features: what k-means clusters on: "auto" (the env's declared ``context_features`` if it has
        them, else the whole observation), None (whole flattened observation), observation indices, Dict keys,
        or a callable on observations
    :param n_partition_samples: initial states sampled to fit the partition and estimate rho
    :param n_envs_per_context: slots per context when DnC makes the VecEnv
    :param max_context_resets: bound on rejection-sampling resets for one initial state in a context; past it
        a ``RuntimeError`` names the context
    :param concurrent_critics: fit the critics of all contexts (one stacked network, TRPO learners) on a second
        thread while the local policies update, which gives the same weights in less wall time where a second
        core is free; None: when this process may run on more than one CPU
    :param learning_rate: learning rate of the local learners' Adam (TRPO: its critic), can be a schedule
    :param n_steps: steps per slot per iteration (a context's batch is ``n_steps * n_envs_per_context``)
    :param batch_size: minibatch size of the local learners that take one (TRPO: of its critic updates; PPO);
        None: the learner's default (TRPO 128, PPO 64); a learner without minibatches (A2C) takes none
    :param gamma: discount factor
    :param gae_lambda: GAE lambda
    :param kl_direction: the trust region's KL of the TRPO learners: "new_old" (KL(new || old), sb3-contrib's) or
        "old_new" (KL(old || new), rllab's and the authors')
    :param target_kl: the TRPO step size of every local policy, the paper's D_KL: the KL of the full action
        distribution (summed over the action dimensions), averaged over the context's states. sb3-contrib's
        ``TRPO`` takes ``target_kl = D_KL / |A|`` for the same step
    :param cg_max_steps: conjugate-gradient iterations
    :param cg_damping: damping of the Fisher-vector products, in sb3-contrib's per-action-dimension scale
    :param line_search_shrinking_factor: backtracking factor of the line search
    :param line_search_max_iter: line-search iterations
    :param n_critic_updates: critic epochs per iteration
    :param normalize_advantage: normalize advantages per context
    :param sub_sampling_factor: sub-sample each context's batch in the TRPO step
        (``target_kl`` to ``sub_sampling_factor`` except ``normalize_advantage`` are the TRPO learner's: None
        leaves the learner's default, 0.01, 15, 0.1, 0.8, 10, 10 and 1; with a learner that does not take one
        (``LOCAL_ALGORITHMS[name].dnc_arguments``) it must stay None)
    :param distillation_lr: Adam learning rate of the distillation
    :param distillation_batch_size: minibatch size of the distillation
    :param distillation_epochs: epochs over the recorded states per (full) distillation
    :param distillation_history: how many recent iterations of states per context the full distillation uses
        (1: the states of the last iteration, the paper's T_i and what the authors' code distils on)
    :param distillation_loss: "kl" (analytic KL(pi_i || pi_c)), "nll" (negative log-likelihood of actions) or "mean"
        (squared error of the means, as the authors' code; the central std set to the locals' pooled one)
    :param stats_window_size: episodes averaged in the rollout statistics
    :param tensorboard_log: TensorBoard log folder (None: no TensorBoard)
    :param policy_kwargs: policy arguments; the default net_arch is (150, 100, 50) for actor and critic;
        ``min_std`` floors the Gaussian's std (rllab's, the authors' 0.01; :mod:`sb3_dnc.dnc.policies`)
    :param verbose: 0 no output, 1 info, 2 debug
    :param seed: seed of the random generators (also of k-means and of the made environments)
    :param device: torch device
    :param _init_setup_model: build the networks at construction
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    #: the variant this class trains when ``variant`` is not given (each method of sb3_dnc.methods declares its own)
    default_variant: ClassVar[str] = DEFAULT_VARIANT
    #: the learner of each context when ``local_algorithm`` is not given
    default_local_algorithm: ClassVar[str] = "trpo"
    policy: ActorCriticPolicy

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy] | GymEnv = "MlpPolicy",
        env: GymEnv | str | None = None,
        n_contexts: int = 4,
        penalty: float = 0.1,
        distillation_period: int = 100,
        variant: str | None = None,
        distillation_schedule: str = "paper",
        reset_schedule: str = "paper",
        penalty_form: str = "paper",
        central_rl: bool = False,
        central_n_steps: int | None = None,
        local_algorithm: str | type[LocalLearner] | None = None,
        local_kwargs: dict[str, Any] | None = None,
        partition: PartitionSpec = None,
        context_features: FeatureSpec | str = "auto",
        n_partition_samples: int = 10_000,
        n_envs_per_context: int = 1,
        max_context_resets: int = 1000,
        concurrent_critics: bool | None = None,
        learning_rate: float | Schedule = 1e-3,
        n_steps: int = 2048,
        batch_size: int | None = None,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        target_kl: float | None = None,
        kl_direction: str | None = None,
        cg_max_steps: int | None = None,
        cg_damping: float | None = None,
        line_search_shrinking_factor: float | None = None,
        line_search_max_iter: int | None = None,
        n_critic_updates: int | None = None,
        normalize_advantage: bool = True,
        sub_sampling_factor: int | None = None,
        distillation_lr: float = 1e-3,
        distillation_batch_size: int = 1000,
        distillation_epochs: int = 30,
        distillation_history: int = 1,
        distillation_loss: str = "mean",
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        variant = self.default_variant if variant is None else variant
        get_variant(variant)
        local_algorithm = self.default_local_algorithm if local_algorithm is None else local_algorithm
        get_local_algorithm(local_algorithm)
        get_schedule(distillation_schedule)
        first_reset(reset_schedule)
        get_variant(variant).penalty_class(penalty_form)
        if central_n_steps is not None and central_n_steps < 1:
            raise ValueError(f"central_n_steps must be >= 1 step per slot (or None), got {central_n_steps!r}")
        _check_hyperparameters(n_contexts, penalty, distillation_period, n_envs_per_context, n_partition_samples)
        if env is None and not _is_policy(policy, self.policy_aliases):
            policy, env = None, policy  # DnC(env): the policy follows the observation space
        env = _make_context_env(env, n_contexts * n_envs_per_context, seed) if env is not None else None
        if policy is None:
            policy = "MultiInputPolicy" if isinstance(env.observation_space, spaces.Dict) else "MlpPolicy"
        policy_kwargs = dict(policy_kwargs or {})
        policy_kwargs.setdefault("net_arch", dict(pi=list(PAPER_NET_ARCH), vf=list(PAPER_NET_ARCH)))
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=gae_lambda,
            ent_coef=0.0,
            vf_coef=0.0,
            max_grad_norm=0.0,
            use_sde=False,
            sde_sample_freq=-1,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            device=device,
            seed=seed,
            _init_setup_model=False,
            supported_action_spaces=(spaces.Box, spaces.Discrete),
        )
        self.n_contexts = n_contexts
        self.penalty = penalty
        self.distillation_period = distillation_period
        self.variant = variant
        self.distillation_schedule = distillation_schedule
        self.reset_schedule = reset_schedule
        self.penalty_form = penalty_form
        self.central_rl = central_rl
        self.central_n_steps = central_n_steps
        self.local_algorithm = local_algorithm
        self.local_kwargs = dict(local_kwargs or {})
        self.partition_spec = partition
        self.context_features = context_features
        self.n_partition_samples = n_partition_samples
        self.n_envs_per_context = n_envs_per_context
        self.max_context_resets = max_context_resets
        self.concurrent_critics = concurrent_critics
        self.batch_size = batch_size
        self.target_kl = target_kl
        self.kl_direction = kl_direction
        self.cg_max_steps = cg_max_steps
        self.cg_damping = cg_damping
        self.line_search_shrinking_factor = line_search_shrinking_factor
        self.line_search_max_iter = line_search_max_iter
        self.n_critic_updates = n_critic_updates
        self.normalize_advantage = normalize_advantage
        self.sub_sampling_factor = sub_sampling_factor
        self.distillation_lr = distillation_lr
        self.distillation_batch_size = distillation_batch_size
        self.distillation_epochs = distillation_epochs
        self.distillation_history = distillation_history
        self.distillation_loss = distillation_loss
        self.partition: ContextPartition | None = None
        self.n_distillations = 0
        self._learner_kwargs()  # a misplaced learner hyperparameter is an error now, not at set-up
        if _init_setup_model:
            if self.env is not None:
                self._check_slots(self.env)
            self._setup_model()

    @property
    def variant_settings(self) -> Variant:
        """The settings of the variant this model trains (penalty, distillation, reset)."""
        return get_variant(self.variant)

    @property
    def local_algorithm_settings(self) -> LocalAlgorithm:
        """The learner of each context and the DnC arguments it takes."""
        return get_local_algorithm(self.local_algorithm)

    # ------------------------------------------------------------------ set-up

    def _setup_model(self) -> None:
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        if not isinstance(self.observation_space, spaces.Box | spaces.Dict):
            raise ValueError(f"DnC supports Box and Dict observation spaces, got {self.observation_space}")
        if self.env is not None:
            if self.partition is None:
                self.partition = build_partition(self.partition_spec, self.env, self.n_contexts, self.context_features,
                                                 self.n_partition_samples, self.seed)
            if self.env.num_envs % self.n_contexts == 0:  # else (a loaded model given an env to predict): no learning
                self._restrict(self.env)
        elif self.partition is None:
            raise ValueError("DnC needs an environment to partition its initial states (got env=None)")
        self.central_learner = self._make_central_learner() if self.central_rl else None
        if self.central_learner is not None:
            self.policy = self.central_learner.policy  # the central policy is the one its RL step trains
        else:
            self.policy = self.policy_class(
                self.observation_space, self.action_space, self.lr_schedule, **self.policy_kwargs
            ).to(self.device)
        self.policy.set_training_mode(False)
        self.learners = [self._make_learner() for _ in range(self.n_contexts)]
        self.local_policies = nn.ModuleList([learner.policy for learner in self.learners])
        self._defer_critics()
        for local in self.local_policies:
            reset_actor(local, self.policy)  # Algorithm 1: pi_i = pi_c
        self.distiller = Distiller(
            self.policy,
            learning_rate=self.distillation_lr,
            batch_size=self.distillation_batch_size,
            n_epochs=self.distillation_epochs,
            history=self.distillation_history,
            loss=self.distillation_loss,
            pool_std=not self.central_rl,  # with its own RL step the central policy learns its std itself
        )
        self.rollout_buffer = None  # type: ignore[assignment]  # each learner holds its context's buffer

    def _check_slots(self, env: VecEnv) -> None:
        if env.num_envs % self.n_contexts != 0:
            raise ValueError(
                f"The VecEnv has n_envs={env.num_envs}, which is not a multiple of n_contexts={self.n_contexts}: "
                "DnC ties an equal number of slots to every context"
            )

    def _restrict(self, env: VecEnv) -> None:
        """Tie the env's slots to the contexts, in consecutive blocks of ``n_envs_per_context``."""
        self._check_slots(env)
        self.n_envs_per_context = env.num_envs // self.n_contexts
        slot_contexts = np.arange(env.num_envs) // self.n_envs_per_context
        self.env = restrict_to_contexts(env, self.partition, slot_contexts, self.max_context_resets)

    def _make_learner(self) -> LocalLearner:
        learner_class = self.local_algorithm_settings.learner_class
        return learner_class.for_context(self.policy_class, self.observation_space, self.action_space,
                                         self.n_envs_per_context, **self._learner_kwargs())

    def _make_central_learner(self) -> LocalLearner:
        """The learner of the central policy's RL step (``central_rl``): every slot, one context's batch."""
        learner_class = self.local_algorithm_settings.learner_class
        kwargs = {**self._learner_kwargs(), "n_steps": self._central_steps()}
        return learner_class.for_context(self.policy_class, self.observation_space, self.action_space,
                                         self.n_contexts * self.n_envs_per_context, **kwargs)

    def _central_steps(self) -> int:
        """Steps per slot of the central policy's rollouts."""
        if self.central_n_steps is not None:
            return self.central_n_steps
        return central_rollout_steps(self.n_steps, self.n_contexts)

    def _learner_kwargs(self) -> dict[str, Any]:
        """The learner's hyperparameters: DnC's shared ones, those of its own DnC takes, then ``local_kwargs``."""
        algorithm = self.local_algorithm_settings
        shared = dict(learning_rate=self.learning_rate, n_steps=self.n_steps,
                      gamma=self.gamma, gae_lambda=self.gae_lambda, normalize_advantage=self.normalize_advantage,
                      stats_window_size=self._stats_window_size, policy_kwargs=self.policy_kwargs, device=self.device)
        own = {name: getattr(self, name) for name in LEARNER_ARGUMENTS if getattr(self, name) is not None}
        foreign = sorted(set(own) - set(algorithm.dnc_arguments))
        if foreign:
            raise ValueError(f"{', '.join(foreign)}: not hyperparameters of the {algorithm.learner_class.__name__} "
                             f"learner (local_algorithm={self.local_algorithm!r}); leave them None and pass its "
                             "own hyperparameters in local_kwargs")
        twice = sorted(set(self.local_kwargs) & (set(shared) | set(own)))
        if twice:
            raise ValueError(f"{', '.join(twice)} in local_kwargs: already set by DnC's argument of the same name; "
                             "pass each hyperparameter once")
        return {**shared, **own, **self.local_kwargs}

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        self._restrict(self.env)

    def _setup_learn(self, total_timesteps: int, callback: MaybeCallback = None, reset_num_timesteps: bool = True,
                     tb_log_name: str = "run", progress_bar: bool = False) -> tuple[int, BaseCallback]:
        if self.env is not None:
            self._check_slots(self.env)
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        for i, learner in enumerate(self.learners):
            learner.set_logger(ContextLogger(self.logger, f"context_{i}"))
            if reset_num_timesteps:
                learner.clear_episodes()
        if self.central_learner is not None:
            self.central_learner.set_logger(ContextLogger(self.logger, "central"))
            if reset_num_timesteps:
                self.central_learner.clear_episodes()
        return result

    # ---------------------------------------------------------------- rollouts

    def _context_slices(self) -> list[slice]:
        k = self.n_envs_per_context
        return [slice(i * k, (i + 1) * k) for i in range(self.n_contexts)]

    def collect_rollouts(self, env: VecEnv, callback: BaseCallback, rollout_buffer: Any, n_rollout_steps: int) -> bool:
        """
        One pass over the VecEnv per step fills every context's buffer: each block of slots acts with its
        context's local policy, all contexts in one batched forward.

        ``rollout_buffer`` is unused: each learner holds the buffer of its context.
        """
        assert self._last_obs is not None, "No previous observation was provided"
        slices = self._context_slices()
        for learner in self.learners:
            learner.policy.set_training_mode(False)
            learner.rollout_buffer.reset()
        act = self._rollout_policy()
        callback.on_rollout_start()
        for _ in range(n_rollout_steps):
            with th.no_grad():
                actions, values, log_probs = act(obs_as_tensor(self._last_obs, self.device))
            # one device-to-host copy each per step, not one per context in the buffers' add
            actions, values, log_probs = actions.cpu().numpy(), values.cpu(), log_probs.cpu()
            new_obs, rewards, dones, infos = env.step(self._env_actions(actions))
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            for context, (learner, s) in enumerate(zip(self.learners, slices)):
                learner.record_episodes(infos[s], dones[s])
                learner.rollout_buffer.add(
                    index_observations(self._last_obs, s),
                    actions[s],
                    self._bootstrap_truncated(learner, rewards[s], dones[s], infos[s]),
                    self._last_episode_starts[s],
                    values[context],
                    log_probs[context],
                )
            self._last_obs, self._last_episode_starts = new_obs, dones
        with th.no_grad():
            for learner, s in zip(self.learners, slices):
                last_values = learner.policy.predict_values(obs_as_tensor(index_observations(new_obs, s), self.device))
                learner.rollout_buffer.compute_returns_and_advantage(last_values=last_values, dones=dones[s])
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def _rollout_policy(self) -> Callable[[PyTorchObs], RolloutOutputs]:
        """All local policies in one batched forward, or one forward per context where they cannot be stacked."""
        policies = list(self.local_policies)
        stacked = StackedPolicies.build(policies)
        if stacked is not None:
            return stacked
        slices = self._context_slices()
        return lambda obs: forward_each(policies, [index_observations(obs, s) for s in slices])

    def _env_actions(self, actions: np.ndarray) -> np.ndarray:
        if not isinstance(self.action_space, spaces.Box):
            return actions
        if self.policy.squash_output:
            return self.policy.unscale_action(actions)
        return np.clip(actions, self.action_space.low, self.action_space.high)

    def _bootstrap_truncated(self, learner: LocalLearner, rewards: np.ndarray, dones: np.ndarray, infos) -> np.ndarray:
        """
        Add gamma * V(terminal state) to the reward of episodes cut by a time limit (as SB3 does), all cut slots in
        one forward: with thousands of slots whose time limits fall on the same step, one forward per slot would
        cost more than the step.
        """
        rewards = rewards.copy()
        cut = [idx for idx in np.flatnonzero(dones).tolist()
               if infos[idx].get("terminal_observation") is not None and infos[idx].get("TimeLimit.truncated", False)]
        if cut:
            terminals = stack_observations([infos[idx]["terminal_observation"] for idx in cut])
            with th.no_grad():
                values = learner.policy.predict_values(learner.policy.obs_to_tensor(terminals)[0]).flatten()
            # the value rounded to the rewards' dtype before the sum, as a Python scalar added to one entry is
            rewards[cut] += (self.gamma * values.cpu().numpy().astype(np.float64)).astype(rewards.dtype)
        return rewards

    # ------------------------------------------------------------------ update

    def train(self) -> None:
        """Update the local policies one after another, then train the central policy as the schedule says."""
        variant = self.variant_settings
        rollouts = [next(learner.rollout_buffer.get(batch_size=None)) for learner in self.learners]
        states = [rollout.observations for rollout in rollouts]
        iteration = Iteration(self.local_policies, self.policy, states, self.partition.weights)
        with ThreadPoolExecutor(max_workers=1) as pool:
            critic_fit = self._start_critic_fit(pool)
            for i, (learner, rollout) in enumerate(zip(self.learners, rollouts)):
                # built now: the penalty's targets include the local policies already updated in this iteration
                penalty = variant.penalty_for(i, iteration, self.penalty, self.penalty_form)
                learner.train(rollout, penalty=penalty, progress_remaining=self._current_progress_remaining)
            self._finish_critic_fit(critic_fit)
        self._n_updates += 1
        self._record_divergences(states)
        if variant.distils:
            self._train_central(variant, rollouts)

    def _defer_critics(self) -> None:
        """Let learners with a separate critic regression (TRPO's) leave it to DnC (:meth:`_start_critic_fit`)."""
        if all(learner.separate_critic for learner in self.learners) and stackable(self.local_policies):
            for learner in self.learners:
                learner.fit_critic_in_train = False

    def _start_critic_fit(self, pool: ThreadPoolExecutor) -> CriticFit | None:
        """
        Prepare the critic epochs of the learners that left them to DnC (a critic plays no part in the
        penalties, so they can run beside the policy updates): every context's at once in one stacked network
        where the critics' Adam states allow, started on ``pool`` if critics are fitted concurrently.
        """
        deferred = [learner for learner in self.learners if not learner.fit_critic_in_train]
        if not deferred:
            return None
        # the learning rate the learners' own schedules set for this update
        learning_rate = deferred[0].lr_schedule(self._current_progress_remaining)
        critics = StackedCritics.build([learner.policy for learner in deferred], learning_rate=learning_rate)
        fit = CriticFit(deferred, critics)
        if critics is not None and self._fits_critics_concurrently():
            fit.future = pool.submit(fit.run)
        return fit

    def _finish_critic_fit(self, fit: CriticFit | None) -> None:
        """Wait for (or run) the critic epochs after the policy updates, and log each context's value loss."""
        if fit is None:
            return
        losses = fit.future.result() if fit.future is not None else fit.run()
        for learner, loss in zip(fit.learners, losses):
            learner.logger.record("train/value_loss", loss)

    def _fits_critics_concurrently(self) -> bool:
        if self.concurrent_critics is not None:
            return self.concurrent_critics
        usable = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else range(os.cpu_count() or 1)
        return len(usable) > 1

    def _train_central(self, variant: Variant, rollouts: list[RolloutBufferSamples]) -> None:
        """
        Distil (fully every R iterations, else as the schedule says), take the central policy's own RL step if
        ``central_rl``, then reset the locals after a full distillation (the authors' order: the locals restart
        from the central policy its RL step improved).
        """
        for i, rollout in enumerate(rollouts):
            self.distiller.add(i, rollout.observations, rollout.actions)
        epochs_every_iteration = get_schedule(self.distillation_schedule).epochs_every_iteration
        full = variant.distils_at(self._n_updates, self.distillation_period, first_reset(self.reset_schedule))
        if full:
            self._distill_fully()
        elif epochs_every_iteration > 0:
            self._record_distillation(self.distiller.distill(list(self.local_policies), self.partition.weights,
                                                             n_epochs=epochs_every_iteration, n_recent=1))
        if self.central_learner is not None:
            self._central_rl_step()
        if full:
            self._reset_locals()

    def distill(self) -> dict[str, float]:
        """
        Distil the local policies into the central one on the recorded states (``distillation_epochs``), then
        reset the local actors to it if the variant does so.

        :return: the distillation statistics (also logged)
        """
        stats = self._distill_fully()
        self._reset_locals()
        return stats

    def _distill_fully(self) -> dict[str, float]:
        stats = self.distiller.distill(list(self.local_policies), self.partition.weights)
        self.n_distillations += 1
        self._record_distillation(stats)
        self.logger.record("distillation/count", self.n_distillations)
        return stats

    def _reset_locals(self) -> None:
        """Set the local actors to the central one, if the variant resets them."""
        if self.variant_settings.reset_locals:
            log_std = get_schedule(self.distillation_schedule).reset_log_std
            for local in self.local_policies:
                reset_actor(local, self.policy, log_std=log_std)

    def _central_rl_step(self) -> None:
        """
        The central policy's rollouts on the unrestricted task, then one update of its learner on them.

        The episodes the local policies had under way are cut (their buffers were bootstrapped at the cut), and
        every slot starts anew in its context afterwards, as rllab's samplers start new paths every iteration.
        """
        learner = self.central_learner
        restriction = find_restriction(self.env)
        if restriction is None:
            raise RuntimeError("central_rl needs DnC's context-restricted env (it lifts the restriction for the "
                               "central policy's rollouts); none is in the env's wrapper chain")
        learner.policy.set_training_mode(False)
        with restriction.lifted():
            self._collect_central_rollouts(learner)
        learner.train(penalty=None, progress_remaining=self._current_progress_remaining)
        self._last_obs = self.env.reset()
        self._last_episode_starts = np.ones((self.env.num_envs,), dtype=bool)

    def _collect_central_rollouts(self, learner: LocalLearner) -> None:
        """Fill the central learner's buffer from fresh episodes on every slot (counted in ``num_timesteps``)."""
        buffer = learner.rollout_buffer
        buffer.reset()
        observations = self.env.reset()
        starts = np.ones((self.env.num_envs,), dtype=bool)
        for _ in range(buffer.buffer_size):
            with th.no_grad():
                actions, values, log_probs = self.policy(obs_as_tensor(observations, self.device))
            actions = actions.cpu().numpy()
            new_observations, rewards, dones, infos = self.env.step(self._env_actions(actions))
            self.num_timesteps += self.env.num_envs
            learner.record_episodes(infos, dones)
            buffer.add(observations, actions, self._bootstrap_truncated(learner, rewards, dones, infos), starts,
                       values, log_probs)
            observations, starts = new_observations, dones
        with th.no_grad():
            last_values = self.policy.predict_values(obs_as_tensor(observations, self.device))
        buffer.compute_returns_and_advantage(last_values=last_values, dones=starts)

    def _record_distillation(self, stats: dict[str, float]) -> None:
        kl_to_central = [stats[f"kl_to_central_{i}"] for i in range(self.n_contexts)]
        self.logger.record("distillation/loss_before", stats["loss_before"])
        self.logger.record("distillation/loss_after", stats["loss_after"])
        self.logger.record("distillation/kl_to_central_mean", float(np.mean(kl_to_central)))
        for i, kl in enumerate(kl_to_central):
            self.logger.record(f"context_{i}/kl_to_central", kl)

    def _record_divergences(self, states: list[PyTorchObs]) -> None:
        if self.n_contexts < 2:
            return
        matrix = pairwise_kl_matrix(list(self.local_policies), states)
        off_diagonal = matrix[~np.eye(self.n_contexts, dtype=bool)]
        self.logger.record("dnc/pairwise_kl_mean", float(off_diagonal.mean()))
        self.logger.record("dnc/pairwise_kl_max", float(off_diagonal.max()))

    def dump_logs(self, iteration: int = 0) -> None:
        for i, learner in enumerate(self.learners):
            if learner.ep_info_buffer:
                self.logger.record(f"context_{i}/ep_rew_mean", safe_mean([info["r"] for info in learner.ep_info_buffer]))
                self.logger.record(f"context_{i}/ep_len_mean", safe_mean([info["l"] for info in learner.ep_info_buffer]))
            if learner.ep_success_buffer:
                self.logger.record(f"context_{i}/success_rate", safe_mean(learner.ep_success_buffer))
            self.logger.record(f"context_{i}/rho", float(self.partition.weights[i]))
        central = self.central_learner
        if central is not None and central.ep_info_buffer:
            # the central policy's stochastic return on the full task (what the authors' diagnostics log)
            self.logger.record("central/ep_rew_mean", safe_mean([info["r"] for info in central.ep_info_buffer]))
            self.logger.record("central/ep_len_mean", safe_mean([info["l"] for info in central.ep_info_buffer]))
        super().dump_logs(iteration)

    def learn(
        self: SelfDnC,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "DnC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfDnC:
        """
        Train, as SB3's ``learn``.

        :param total_timesteps: environment steps to train for; None: the task's shipped budget (``n_timesteps``
            of its method's entry, ``sb3_dnc.shipped``), for the project's tasks only. A new run whose budget
            gives a variant that distils every ``distillation_period`` iterations fewer than 3 distillations
            warns, naming the period that would give 3
        :param callback: callback(s) called at every step
        :param log_interval: iterations between logs
        :param tb_log_name: name of the TensorBoard run
        :param reset_num_timesteps: start the timestep count (and the episode statistics) anew
        :param progress_bar: show a progress bar
        :return: the trained model
        """
        if total_timesteps is None:
            # the budgets live with the zoo's files, outside the algorithm package
            from sb3_dnc.shipped import shipped_timesteps, task_id

            if self.env is None:
                raise ValueError("learn() needs an environment: DnC.load(path, env=...) or set_env(env) first")
            method = self.local_algorithm_settings.method(self.variant_settings.method)
            if method is None:
                raise ValueError(f"learn() needs total_timesteps: the {self.local_algorithm_settings.learner_class.__name__} "
                                 "learner has no shipped hyperparameter files")
            total_timesteps = shipped_timesteps(method, task_id(self.env))
        self._warn_if_rarely_distilled(total_timesteps, reset_num_timesteps)
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    @property
    def samples_per_iteration(self) -> int:
        """Environment steps of one iteration: every context's batch, and the central policy's own rollouts."""
        slots = self.n_contexts * self.n_envs_per_context
        return slots * (self.n_steps + (self._central_steps() if self.central_rl else 0))

    def _warn_if_rarely_distilled(self, total_timesteps: int, reset_num_timesteps: bool) -> None:
        """
        Warn when a new run's budget gives a periodically distilling variant fewer than ``MIN_DISTILLATIONS`` full
        distillations (and resets): the paper's R (100) assumes its budgets, a user's million samples may never
        reach the first one.
        """
        variant = self.variant_settings
        if not (variant.tunes_distillation_period and reset_num_timesteps):  # a continued run's caller knows its plan
            return
        iterations = -(-total_timesteps // self.samples_per_iteration)
        first = first_reset(self.reset_schedule) or self.distillation_period
        distillations = sum(variant.distils_at(i, self.distillation_period, first) for i in range(1, iterations + 1))
        if distillations < MIN_DISTILLATIONS:
            suggested = max(1, iterations // MIN_DISTILLATIONS)
            warnings.warn(
                f"learn({total_timesteps}) runs {iterations} iterations of {self.samples_per_iteration} samples "
                f"(n_steps={self.n_steps} x {self.n_contexts * self.n_envs_per_context} slots): with "
                f"distillation_period={self.distillation_period} the local policies are distilled into the central "
                f"policy and reset {distillations} time(s). Set distillation_period={suggested} (or less) for at "
                f"least {MIN_DISTILLATIONS}, or train longer",
                UserWarning,
                stacklevel=3,
            )

    # -------------------------------------------------------------- inference

    def local_ensemble(self) -> LocalEnsemble:
        """The oracle ensemble of the local policies (paper, Appendix D), with SB3's ``predict``."""
        return LocalEnsemble(list(self.local_policies), self.partition, self.get_vec_normalize_env())

    # ---------------------------------------------------------- save and load

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "learners", "local_policies", "distiller", "central_learner"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        local_optimizers = [f"local_policies.{i}.optimizer" for i in range(self.n_contexts)]
        # the central policy's own optimizer only trains its critic, in its RL step
        central_optimizer = ["policy.optimizer"] if self.central_rl else []
        return ["policy", "local_policies", "distiller.optimizer", *local_optimizers, *central_optimizer], []


def _check_hyperparameters(
    n_contexts: int, penalty: float, distillation_period: int, n_envs_per_context: int, n_partition_samples: int
) -> None:
    if not isinstance(n_contexts, int | np.integer) or n_contexts < 1:
        raise ValueError(f"n_contexts must be an integer >= 1, got {n_contexts!r}")
    if not np.isfinite(penalty) or penalty < 0:
        raise ValueError(f"penalty (alpha) must be a finite number >= 0, got {penalty!r}")
    if distillation_period < 1:
        raise ValueError(f"distillation_period must be >= 1 iteration, got {distillation_period!r}")
    if n_envs_per_context < 1:
        raise ValueError(f"n_envs_per_context must be >= 1, got {n_envs_per_context!r}")
    if n_partition_samples < n_contexts:
        raise ValueError(f"n_partition_samples must be >= n_contexts ({n_contexts}), got {n_partition_samples!r}")


def _is_policy(policy: Any, aliases: dict[str, type[BasePolicy]]) -> bool:
    return (isinstance(policy, str) and policy in aliases) or (isinstance(policy, type) and issubclass(policy, BasePolicy))


def _make_context_env(env: GymEnv | str, n_envs: int, seed: int | None) -> GymEnv:
    """
    Make the VecEnv from an env id or an Env with a spec (:func:`~sb3_dnc.dnc.vec_env_factory.make_env_vec_env`:
    the factory its task package registered, else a DummyVecEnv); other envs are used as given.
    """
    if isinstance(env, str):
        return make_env_vec_env(env, n_envs, seed)
    if isinstance(env, gym.Env) and env.spec is not None:
        return make_env_vec_env(env.spec, n_envs, seed)
    return env


@dataclass
class CriticFit:
    """
    One iteration's critic epochs of the learners that left them to DnC.

    :param learners: those learners
    :param critics: their critics stacked, or None (Adam states at different step counts: each fits its own,
        after the policy updates, since its optimizer also holds the actor's parameters)
    :param future: the fit running on another thread, if it was started concurrently
    """

    learners: list[LocalLearner]
    critics: StackedCritics | None
    future: Future | None = None

    def run(self) -> list[float]:
        """Fit the critics; each learner's mean minibatch value loss."""
        if self.critics is None:
            return [learner.fit_critic() for learner in self.learners]
        buffers = [learner.rollout_buffer for learner in self.learners]
        first = self.learners[0]
        return self.critics.fit(buffers, n_epochs=first.critic_epochs, batch_size=first.critic_batch_size)
