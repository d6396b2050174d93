"""Divide-and-Conquer Reinforcement Learning (Ghosh et al., ICLR 2018) as an SB3 on-policy algorithm."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, PyTorchObs, RolloutBufferSamples
from stable_baselines3.common.utils import obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from sb3_dnc.dnc.central_rl import CentralRL, WholeEpisodes, central_min_steps, central_rl_overrides
from sb3_dnc.dnc.context_logger import ContextLogger, record_episodes
from sb3_dnc.dnc.contexts import (
    ContextPartition,
    FeatureSpec,
    PartitionSpec,
    build_partition,
    find_restriction,
    restrict_to_contexts,
)
from sb3_dnc.dnc.diagnostics import record_divergences
from sb3_dnc.dnc.distillation import (
    CentralSchedule,
    Distiller,
    auto_period,
    record_distillation,
    reset_actor,
    split_distillation_kwargs,
)
from sb3_dnc.dnc.ensemble import LocalEnsemble
from sb3_dnc.dnc.hooks import default_budget
from sb3_dnc.dnc.legacy import refuse_moved_arguments, upgrade_flat_layout
from sb3_dnc.dnc.local_learner import LocalLearner, check_learner_kwargs, get_local_learner
from sb3_dnc.dnc.observations import index_observations
from sb3_dnc.dnc.penalty import Iteration
from sb3_dnc.dnc.policies import CnnPolicy, MlpPolicy, MultiInputPolicy
from sb3_dnc.dnc.rollouts import RolloutSink, env_actions, rollout_policy
from sb3_dnc.dnc.stacked import RolloutOutputs, StackedCriticFit, forward_each
from sb3_dnc.dnc.threads import torch_threads, usable_cpus
from sb3_dnc.dnc.variants import DEFAULT_VARIANT, Variant, get_variant
from sb3_dnc.dnc.vec_env_factory import is_policy, make_env_vec_env

SelfDnC = TypeVar("SelfDnC", bound="DnC")

PAPER_NET_ARCH = [150, 100, 50]  # Appendix A: mean network with hidden layers 150, 100, 50

class DnC(OnPolicyAlgorithm):
    """
    Divide-and-Conquer Reinforcement Learning (DnC).

    Paper: https://arxiv.org/abs/1711.09874 (Ghosh, Singh, Rajeswaran, Kumar, Levine, ICLR 2018)

    The initial states are partitioned into contexts; one learner per context (TRPO as in the paper, PPO or A2C)
    collects its own trajectories and optimizes its local policy with a KL penalty towards the other local
    policies (Eq. 5); every ``distillation_period`` iterations the local policies are distilled into the central
    policy (Eq. 6) and the local actors are reset to it. ``predict`` acts with the central policy, which needs no
    context.

    ``DnC("Picking-v0")`` (an env id, or an Env, as the only positional argument) is the same as
    ``DnC("MlpPolicy", "Picking-v0")``, and ``learn()`` without a budget trains a project task for its shipped
    budget (``n_timesteps`` of ``sb3_dnc/hyperparams/dnc.yml``).

    :param policy: the policy model (MlpPolicy, MultiInputPolicy, CnnPolicy), or the env when given alone
    :param env: an id or an Env with a spec (DnC makes ``n_contexts * n_envs_per_context`` slots: the VecEnv its
        task package registered, else a DummyVecEnv), or a VecEnv whose ``n_envs`` is a multiple of ``n_contexts``
        (slots tied to contexts in consecutive blocks), possibly under VecNormalize
    :param n_contexts: number of contexts (local policies)
    :param penalty: the penalty coefficient alpha (>= 0)
    :param distillation_period: R, iterations between distillations (and resets) of the local policies; "auto":
        chosen by each ``learn()`` that starts a new run, from the iterations its budget takes, about a tenth of them
        (at least 1, at most the paper's 100: at least 3 distillations); a continued run
        (``reset_num_timesteps=False``) and the first ``learn()`` of a loaded model keep it
        (``resolved_distillation_period`` holds the R in force, saved with the model)
    :param variant: "dnc", "centralized", "distral", "unconstrained" or "no_distillation" (paper, Section 5);
        None: the class's ``default_variant``
    :param penalty_form: the pairwise penalty's form: "paper" (Eq. 5) or "authors" (their ``kl_on_others``; with 4
        equal contexts Eq. 5 at alpha is about it at 0.375 alpha); only the pairwise variants take "authors"
    :param local_learner: the learner of each context: "trpo" (the paper's), "ppo", "a2c", another name of
        :data:`~sb3_dnc.dnc.local_learner.LOCAL_LEARNERS` or a :class:`~sb3_dnc.dnc.local_learner.LocalLearner`
        subclass; None: the class's ``default_local_learner``
    :param local_kwargs: the learner's own hyperparameters (TRPO's ``target_kl``, the paper's D_KL, ``batch_size``,
        ``n_critic_updates``, ...; PPO's ``n_epochs``, ``clip_range``, ...); those every learner shares (``n_steps``,
        ``gamma``, ``learning_rate``, ...) are DnC's; ``normalize_advantage`` is True unless given here
    :param distillation_kwargs: the :class:`~sb3_dnc.dnc.distillation.Distiller`'s ``learning_rate`` (1e-3),
        ``batch_size`` (1000), ``n_epochs`` (30), ``history`` (1) and ``loss`` ("mean", "kl" or "nll"), and the
        :class:`~sb3_dnc.dnc.distillation.CentralSchedule`'s ``first_distillation`` and ``between_distillations``
        ("paper", Algorithm 1, or "authors", their code) and ``reset_optimizer`` (False)
    :param central_rl: also train the central policy by RL every iteration, as the authors' code does
        (:class:`~sb3_dnc.dnc.central_rl.CentralRL`; its samples count in ``num_timesteps``): True, or a dict of the
        central learner's hyperparameters that differ from the locals' (``n_steps`` per slot: one context's batch)
    :param partition: None for k-means on ``context_features``; "grid" for the manual 2 x 2 grid the env declares
        (``context_grid``); a :class:`ContextPartition`; or a callable from observations to context ids
    :param context_features: what k-means clusters on: "auto" (the env's declared ``context_features``, else the
        whole observation), None (the whole observation), observation indices, Dict keys, or a callable
    :param n_partition_samples: initial states sampled to fit the partition and estimate rho
    :param n_envs_per_context: slots per context when DnC makes the VecEnv
    :param max_context_resets: bound on rejection-sampling resets for one initial state in a context
    :param learning_rate: learning rate of the local learners' optimizer (TRPO: its critic's), can be a schedule
    :param n_steps: steps per slot per iteration (a context's batch is ``n_steps * n_envs_per_context``)
    :param gamma: discount factor
    :param gae_lambda: GAE lambda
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
        "MlpPolicy": MlpPolicy, "CnnPolicy": CnnPolicy, "MultiInputPolicy": MultiInputPolicy}
    #: the variant this class trains when ``variant`` is not given (each method of sb3_dnc.methods declares its own)
    default_variant: ClassVar[str] = DEFAULT_VARIANT
    #: the learner of each context when ``local_learner`` is not given
    default_local_learner: ClassVar[str] = "trpo"
    #: what DnC gives every local learner unless ``local_kwargs`` says otherwise: advantages normalized per context
    local_defaults: ClassVar[dict[str, Any]] = {"normalize_advantage": True}
    policy: ActorCriticPolicy

    @refuse_moved_arguments
    def __init__(
        self,
        policy: str | type[ActorCriticPolicy] | GymEnv = "MlpPolicy",
        env: GymEnv | str | None = None,
        n_contexts: int = 4,
        penalty: float = 0.1,
        distillation_period: int | str = "auto",
        variant: str | None = None,
        penalty_form: str = "paper",
        local_learner: str | type[LocalLearner] | None = None,
        local_kwargs: dict[str, Any] | None = None,
        distillation_kwargs: dict[str, Any] | None = None,
        central_rl: bool | dict[str, Any] = False,
        partition: PartitionSpec = None,
        context_features: FeatureSpec | str = "auto",
        n_partition_samples: int = 10_000,
        n_envs_per_context: int = 1,
        max_context_resets: int = 1000,
        learning_rate: float | Callable[[float], float] = 1e-3,
        n_steps: int = 2048,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if env is None and not is_policy(policy, self.policy_aliases):
            policy, env = None, policy  # DnC(env): the policy follows the observation space
        self.n_contexts = n_contexts
        self.penalty = penalty
        self.distillation_period = distillation_period
        self.resolved_distillation_period = None if distillation_period == "auto" else distillation_period
        self.variant = self.default_variant if variant is None else variant
        self.penalty_form = penalty_form
        self.local_learner = self.default_local_learner if local_learner is None else local_learner
        self.local_kwargs = dict(local_kwargs or {})
        self.distillation_kwargs = dict(distillation_kwargs or {})
        self.central_rl = central_rl
        self.n_envs_per_context = n_envs_per_context
        self.n_partition_samples = n_partition_samples
        self._check_settings()
        env = make_env_vec_env(env, n_contexts * n_envs_per_context, seed) if env is not None else None
        if policy is None:
            policy = "MultiInputPolicy" if isinstance(env.observation_space, spaces.Dict) else "MlpPolicy"
        policy_kwargs = dict(policy_kwargs or {})
        policy_kwargs.setdefault("net_arch", dict(pi=list(PAPER_NET_ARCH), vf=list(PAPER_NET_ARCH)))
        super().__init__(
            policy, env, learning_rate=learning_rate, n_steps=n_steps, gamma=gamma, gae_lambda=gae_lambda,
            ent_coef=0.0, vf_coef=0.0, max_grad_norm=0.0, use_sde=False, sde_sample_freq=-1,  # the learners' own
            stats_window_size=stats_window_size, tensorboard_log=tensorboard_log, policy_kwargs=policy_kwargs,
            verbose=verbose, device=device, seed=seed, _init_setup_model=False,
            supported_action_spaces=(spaces.Box, spaces.Discrete),
        )
        self.partition_spec = partition
        self.context_features = context_features
        self.max_context_resets = max_context_resets
        self.partition: ContextPartition | None = None
        self.n_distillations = 0
        self._stop_training = False
        self._loaded_period = False
        #: torch's threads for the updates (None: every usable CPU; the rollouts keep torch's own setting)
        self.update_threads: int | None = None
        if _init_setup_model:
            self._setup_model()

    def _check_settings(self) -> None:
        """Refuse a bad setting at construction, with what is expected, before anything is built."""
        if not isinstance(self.n_contexts, int | np.integer) or self.n_contexts < 1:
            raise ValueError(f"n_contexts must be an integer >= 1, got {self.n_contexts!r}")
        if not np.isfinite(self.penalty) or self.penalty < 0:
            raise ValueError(f"penalty (alpha) must be a finite number >= 0, got {self.penalty!r}")
        if self.n_envs_per_context < 1:
            raise ValueError(f"n_envs_per_context must be >= 1, got {self.n_envs_per_context!r}")
        if self.n_partition_samples < self.n_contexts:
            raise ValueError(f"n_partition_samples must be >= n_contexts ({self.n_contexts}), "
                             f"got {self.n_partition_samples!r}")
        self.variant_settings.penalty_class(self.penalty_form)
        # the period and the schedule's names (an "auto" period is checked as the 1 it could become)
        period = self.resolved_distillation_period
        CentralSchedule(self.variant_settings, 1 if period is None else period,
                        **split_distillation_kwargs(self.distillation_kwargs)[0])
        learner_class = get_local_learner(self.local_learner)
        check_learner_kwargs(learner_class, self.local_kwargs, "local_kwargs")
        check_learner_kwargs(learner_class, central_rl_overrides(self.central_rl) or {}, "central_rl")

    @property
    def variant_settings(self) -> Variant:
        """The settings of the variant this model trains (penalty, distillation, reset)."""
        return get_variant(self.variant)

    @property
    def central_schedule(self) -> CentralSchedule:
        """When the central policy is distilled and the locals reset."""
        if self.resolved_distillation_period is None:
            raise RuntimeError("distillation_period='auto' is chosen when learn() starts a run: call learn() first")
        return CentralSchedule(self.variant_settings, self.resolved_distillation_period,
                               **split_distillation_kwargs(self.distillation_kwargs)[0])

    def _setup_model(self) -> None:
        upgrade_flat_layout(self.__dict__)  # a model saved with the flat arguments
        # a loaded model's first learn keeps its "auto" period (at construction none is chosen yet)
        self._loaded_period = self.resolved_distillation_period is not None
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        if not isinstance(self.observation_space, spaces.Box | spaces.Dict):
            raise ValueError(f"DnC supports Box and Dict observation spaces, got {self.observation_space}")
        if self.env is not None and (self.partition is None or self.env.num_envs % self.n_contexts == 0):
            self._restrict(self.env)  # a loaded model given an env that does not split over its contexts only predicts
        elif self.partition is None:
            raise ValueError("DnC needs an environment to partition its initial states (got env=None)")
        learner_class = get_local_learner(self.local_learner)
        central = self._central_learner_kwargs()
        self.central_step = None if central is None else CentralRL.build(
            learner_class, self.policy_class, self.observation_space, self.action_space,
            self.n_contexts * self.n_envs_per_context, **central)
        if self.central_step is not None:
            self.policy = self.central_step.policy  # the central policy is the one its RL step trains
        else:
            self.policy = self.policy_class(
                self.observation_space, self.action_space, self.lr_schedule, **self.policy_kwargs
            ).to(self.device)
        self.policy.set_training_mode(False)
        self.learners = [learner_class.for_context(self.policy_class, self.observation_space, self.action_space,
                                                   self.n_envs_per_context, **self._learner_kwargs())
                         for _ in range(self.n_contexts)]
        self.local_policies = nn.ModuleList([learner.policy for learner in self.learners])
        self.critic_fit = StackedCriticFit(self.learners)
        for local in self.local_policies:
            reset_actor(local, self.policy)  # Algorithm 1: pi_i = pi_c
        # with its own RL step the central policy learns its std itself
        distiller_kwargs = split_distillation_kwargs(self.distillation_kwargs)[1]
        self.distiller = Distiller(self.policy, pool_std=self.central_step is None, **distiller_kwargs)
        self.rollout_buffer = None  # type: ignore[assignment]  # each learner holds its context's buffer

    def _restrict(self, env: VecEnv) -> None:
        """Tie the env's slots to the contexts in consecutive blocks of ``n_envs_per_context``, after partitioning its
        initial states if the model has no partition yet."""
        if env.num_envs % self.n_contexts != 0:
            raise ValueError(f"The VecEnv has n_envs={env.num_envs}, which is not a multiple of n_contexts="
                             f"{self.n_contexts}: DnC ties an equal number of slots to every context")
        if self.partition is None:
            self.partition = build_partition(self.partition_spec, env, self.n_contexts, self.context_features,
                                             self.n_partition_samples, self.seed)
        self.n_envs_per_context = env.num_envs // self.n_contexts
        slot_contexts = np.arange(env.num_envs) // self.n_envs_per_context
        self.env = restrict_to_contexts(env, self.partition, slot_contexts, self.max_context_resets)

    def _central_learner_kwargs(self) -> dict[str, Any] | None:
        """The central learner's hyperparameters (None: no central RL step): the locals', over one context's batch."""
        overrides = central_rl_overrides(self.central_rl)
        if overrides is None:
            return None
        return {**self._learner_kwargs(), "n_steps": central_min_steps(self.n_steps, self.n_contexts), **overrides}

    def _learner_kwargs(self) -> dict[str, Any]:
        """A local learner's hyperparameters: those DnC shares with every learner, then ``local_kwargs``."""
        shared = dict(learning_rate=self.learning_rate, n_steps=self.n_steps, gamma=self.gamma,
                      gae_lambda=self.gae_lambda, stats_window_size=self._stats_window_size,
                      policy_kwargs=self.policy_kwargs, device=self.device)
        twice = sorted(set(self.local_kwargs) & set(shared))
        if twice:
            raise ValueError(f"{', '.join(twice)} in local_kwargs: DnC's own argument(s) of that name set it for "
                             "every learner; pass each hyperparameter once")
        return {**shared, **self.local_defaults, **self.local_kwargs}

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        self._restrict(self.env)

    def _setup_learn(self, total_timesteps: int, callback: MaybeCallback = None, reset_num_timesteps: bool = True,
                     tb_log_name: str = "run", progress_bar: bool = False) -> tuple[int, BaseCallback]:
        if self.env is not None and find_restriction(self.env) is None:
            self._restrict(self.env)  # a loaded model given an env to predict with: learning needs whole contexts
        total_timesteps, callback = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name,
                                                         progress_bar)
        self._callback = callback  # the central policy's rollouts (in train) call it too
        self._stop_training = False
        for i, learner in enumerate(self.learners):
            learner.set_logger(ContextLogger(self.logger, f"context_{i}"))
            if reset_num_timesteps:
                learner.clear_episodes()
        if self.central_step is not None:
            self.central_step.set_logger(self.logger, clear_episodes=reset_num_timesteps)
        return total_timesteps, callback

    def _context_slices(self) -> list[slice]:
        k = self.n_envs_per_context
        return [slice(i * k, (i + 1) * k) for i in range(self.n_contexts)]

    def collect_rollouts(self, env: VecEnv, callback: BaseCallback, rollout_buffer: Any, n_rollout_steps: int) -> bool:
        """One pass over the VecEnv per step fills every context's buffer (each learner holds its own; ``rollout_buffer``
        is unused): each block of slots acts with its context's local policy, all contexts in one batched forward."""
        if self._stop_training:  # a callback asked to stop during the central policy's rollouts
            return False
        slices = self._context_slices()
        return self._rollout(env, callback, self.learners, slices, rollout_policy(list(self.local_policies), slices),
                             n_rollout_steps)

    def _rollout(
        self,
        env: VecEnv,
        callback: BaseCallback,
        learners: Sequence[RolloutSink],
        slices: list[slice],
        act: Callable[[PyTorchObs], RolloutOutputs],
        n_rollout_steps: int,
    ) -> bool:
        """
        Fill each learner's buffer (or the central policy's :class:`WholeEpisodes`) from its block of slots, acting
        with ``act`` on all slots at once (SB3's ``collect_rollouts``: callbacks, episode statistics and the bootstrap
        of time-limit cuts included).

        :return: False if a callback asked to stop training
        """
        assert self._last_obs is not None, "No previous observation was provided"
        for learner in learners:
            learner.start_rollout()
        callback.on_rollout_start()
        for _ in range(n_rollout_steps):
            with th.no_grad():
                actions, values, log_probs = act(obs_as_tensor(self._last_obs, self.device))
            # one device-to-host copy each per step, not one per context in the buffers' add
            actions, values, log_probs = actions.cpu().numpy(), values.cpu(), log_probs.cpu()
            new_obs, rewards, dones, infos = env.step(env_actions(self.policy, self.action_space, actions))
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            for group, (learner, s) in enumerate(zip(learners, slices)):
                learner.add_step(index_observations(self._last_obs, s), actions[s], rewards[s],
                                 self._last_episode_starts[s], values[group], log_probs[group], dones[s], infos[s],
                                 self.gamma)
            self._last_obs, self._last_episode_starts = new_obs, dones
        for learner, s in zip(learners, slices):
            learner.finish_rollout(obs_as_tensor(index_observations(new_obs, s), self.device), dones[s])
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def _collect_central(self, episodes: WholeEpisodes) -> bool:
        """The central policy's rollouts: every slot, whole episodes started anew, into its learner's buffer."""
        self._last_obs = self.env.reset()
        self._last_episode_starts = np.ones((self.env.num_envs,), dtype=bool)
        callback = getattr(self, "_callback", None) or self._init_callback(None)
        with torch_threads(self._rollout_threads):  # beside the simulator's threads, as the locals' rollouts
            return self._rollout(self.env, callback, [episodes], [slice(None)],
                                 lambda obs: forward_each([episodes.policy], [obs]), episodes.n_steps)

    def train(self) -> None:
        """Update the local policies one after another, then train the central policy as the schedule says, with torch's
        threads at ``update_threads`` (None: every usable CPU) while the env is idle."""
        self._rollout_threads = th.get_num_threads()  # the central policy's rollouts, if any, step with these
        with torch_threads(self.update_threads or usable_cpus()):
            self._update()

    def _update(self) -> None:
        variant = self.variant_settings
        rollouts = [next(learner.rollout_buffer.get(batch_size=None)) for learner in self.learners]
        states = [rollout.observations for rollout in rollouts]
        iteration = Iteration(self.local_policies, self.policy, states, self.partition.weights)
        with self.critic_fit.beside(self._current_progress_remaining):
            for i, (learner, rollout) in enumerate(zip(self.learners, rollouts)):
                # built now: the penalty's targets include the local policies already updated in this iteration
                penalty = variant.penalty_for(i, iteration, self.penalty, self.penalty_form)
                learner.train(rollout, penalty=penalty, progress_remaining=self._current_progress_remaining)
        self._n_updates += 1
        if self.n_contexts > 1:
            record_divergences(self.logger, list(self.local_policies), states)
        if variant.distils:
            self._train_central(rollouts)

    def _train_central(self, rollouts: list[RolloutBufferSamples]) -> None:
        """The central policy's training after the local updates, as its schedule says (:class:`CentralSchedule`)."""
        for i, rollout in enumerate(rollouts):
            self.distiller.add(i, rollout.observations, rollout.actions)
        rl_step = self._central_rl_step if self.central_step is not None else None
        if self.central_schedule.after_iteration(self._n_updates, self.distiller, list(self.local_policies),
                                                 self.partition.weights, self.logger, rl_step):
            self._count_distillation()

    def _central_rl_step(self) -> None:
        """The central policy's own RL step (``central_rl``); afterwards every slot starts anew in its context."""
        if not self.central_step.step(self.env, self._collect_central, self._current_progress_remaining):
            self._stop_training = True
        self._last_obs = self.env.reset()
        self._last_episode_starts = np.ones((self.env.num_envs,), dtype=bool)

    def distill(self) -> dict[str, float]:
        """
        Distil the local policies into the central one on the recorded states (``n_epochs`` of
        ``distillation_kwargs``), then reset the local actors to it if the variant does so.

        :return: the distillation statistics (also logged)
        """
        stats = self.distiller.distill(list(self.local_policies), self.partition.weights)
        record_distillation(self.logger, stats)
        self._count_distillation()
        self.central_schedule.reset(list(self.local_policies), self.policy)
        return stats

    def _count_distillation(self) -> None:
        self.n_distillations += 1
        self.logger.record("distillation/count", self.n_distillations)

    def dump_logs(self, iteration: int = 0) -> None:
        for i, learner in enumerate(self.learners):
            record_episodes(self.logger, f"context_{i}", learner)
            self.logger.record(f"context_{i}/rho", float(self.partition.weights[i]))
        if self.resolved_distillation_period is not None:
            self.logger.record("distillation/period", self.resolved_distillation_period)
        if self.central_step is not None:
            # the central policy's stochastic return on the full task (what the authors' diagnostics log)
            record_episodes(self.logger, "central", self.central_step.learner)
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
        Train, as SB3's ``learn``; ``total_timesteps=None`` takes the task's shipped budget (the lookup a plugin layer
        installs, :func:`~sb3_dnc.dnc.hooks.register_default_budget`). A new run chooses an "auto" distillation period
        from its budget (a loaded model's first run keeps it); a new run whose given period distils fewer than 3 times
        warns, naming one that would distil 3 times.
        """
        if total_timesteps is None:
            total_timesteps = default_budget(self)
        if self.distillation_period == "auto" and (self.resolved_distillation_period is None or
                                                   (reset_num_timesteps and not self._loaded_period)):
            self.resolved_distillation_period = auto_period(-(-total_timesteps // self.samples_per_iteration))
        elif reset_num_timesteps and self.variant_settings.tunes_distillation_period:  # a continued run knows its plan
            self.central_schedule.warn_if_rare(total_timesteps, self.samples_per_iteration)
        self._loaded_period = False
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)

    @property
    def samples_per_iteration(self) -> int:
        """Environment steps of one iteration: every context's batch, and the central policy's own rollouts (whole
        episodes: :meth:`CentralRL.rollout_steps`, which needs the env)."""
        slots = self.n_contexts * self.n_envs_per_context
        return slots * (self.n_steps + (self.central_step.rollout_steps(self.env) if self.central_step else 0))

    def local_ensemble(self) -> LocalEnsemble:
        """The oracle ensemble of the local policies (paper, Appendix D), with SB3's ``predict``."""
        return LocalEnsemble(list(self.local_policies), self.partition, self.get_vec_normalize_env())

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "learners", "local_policies", "distiller", "central_step",
                "critic_fit", "_callback", "_stop_training", "_loaded_period", "_rollout_threads"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        local_optimizers = [f"local_policies.{i}.optimizer" for i in range(self.n_contexts)]
        # the central policy's own optimizer only trains its critic, in its RL step
        central_optimizer = ["policy.optimizer"] if central_rl_overrides(self.central_rl) is not None else []
        return ["policy", "local_policies", "distiller.optimizer", *local_optimizers, *central_optimizer], []
