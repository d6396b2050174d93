"""What DnC needs of the learner of one context: the interface every local learner implements."""

from __future__ import annotations

import inspect
from collections import deque
from collections.abc import Callable
from typing import Any, ClassVar, Protocol, TypeVar, runtime_checkable

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictRolloutBuffer, RolloutBuffer
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import RolloutBufferSamples

from sb3_dnc.dnc.observations import stack_observations

# A penalty callback: the learner's current policy -> a differentiable scalar subtracted from its objective
PenaltyCallback = Callable[[ActorCriticPolicy], th.Tensor]

SelfLocalLearner = TypeVar("SelfLocalLearner", bound="LocalLearner")

# the action distributions the penalties compare (diagonal Gaussian, categorical)
SUPPORTED_ACTION_SPACES = (spaces.Box, spaces.Discrete)
# the buffers DnC fills (it adds one step of every slot at a time, as SB3's collect_rollouts does)
SUPPORTED_BUFFERS = (None, RolloutBuffer, DictRolloutBuffer)


@runtime_checkable
class SubsampledPenalty(Protocol):
    """A penalty callback that can also be evaluated on a random part of its states (DnC's penalties can)."""

    def __call__(self, policy: ActorCriticPolicy) -> th.Tensor: ...

    def subsample(self, fraction: float) -> PenaltyCallback:
        """The penalty on a uniform random ``fraction`` of its states: an unbiased estimate of it."""
        ...


class LocalLearner(OnPolicyAlgorithm):
    """
    An on-policy algorithm that can learn one context of DnC: it owns a policy, its optimizer and a rollout
    buffer, but no environment. DnC collects every context's rollouts in one pass over its VecEnv, fills the
    learners' buffers, fetches each batch once and hands it to :meth:`train` with the context's penalty.

    A learner also works on its own, as the algorithm it extends (``learn`` on an env, then ``train()`` with
    no arguments fetches its own buffer and uses no penalty). Subclasses implement ``_update``.

    Refused with a ``ValueError``, for every learner: gSDE (``use_sde=True``), rollout buffer classes other than
    SB3's ``RolloutBuffer`` and ``DictRolloutBuffer``, and action spaces other than ``Box`` and ``Discrete``.
    """

    policy: ActorCriticPolicy
    rollout_buffer: RolloutBuffer
    #: whether ``_update`` reads the whole batch; a learner that draws its minibatches from its buffer itself
    #: (PPO) gets ``rollout=None`` when ``train`` is called without one, and no batch is fetched for it
    uses_whole_batch: ClassVar[bool] = True
    #: whether the critic's regression is separate from the policy step (TRPO's): then DnC may fit every
    #: context's critic itself, at once and beside the policy updates (:meth:`fit_critic`, ``critic_epochs``,
    #: ``critic_batch_size``), after setting ``fit_critic_in_train`` to False
    separate_critic: ClassVar[bool] = False
    #: with a separate critic: run :meth:`fit_critic` in ``train`` (DnC turns it off where it fits them itself)
    fit_critic_in_train: bool = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        _refuse_unsupported(type(self).__name__, kwargs)
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        if not isinstance(self.action_space, SUPPORTED_ACTION_SPACES):
            raise ValueError(f"{type(self).__name__} supports Box and Discrete action spaces, got {self.action_space} "
                             "(the penalties compare diagonal Gaussian or categorical action distributions)")
        super()._setup_model()
        foreach_steps(self.policy.optimizer)


    @classmethod
    def for_context(
        cls: type[SelfLocalLearner],
        policy: str | type[ActorCriticPolicy],
        observation_space: spaces.Space,
        action_space: spaces.Space,
        n_envs: int,
        **kwargs: Any,
    ) -> SelfLocalLearner:
        """
        A learner without an environment, for the slots of one context.

        :param policy: the policy class (or its alias)
        :param observation_space: the observation space of the task
        :param action_space: the action space of the task
        :param n_envs: the number of slots of the context (the rollout buffer's ``n_envs``)
        :param kwargs: the algorithm's other constructor arguments
        :return: the learner, with its policy, optimizer and rollout buffer built
        """
        learner = cls(policy, env=None, _init_setup_model=False, **kwargs)
        learner.observation_space, learner.action_space, learner.n_envs = observation_space, action_space, n_envs
        learner._setup_model()
        # without an env, nothing else creates the episode statistics (SB3 does it in _setup_learn)
        learner.ep_info_buffer = deque(maxlen=learner._stats_window_size)
        learner.ep_success_buffer = deque(maxlen=learner._stats_window_size)
        return learner

    def train(
        self,
        rollout: RolloutBufferSamples | None = None,
        penalty: PenaltyCallback | None = None,
        progress_remaining: float | None = None,
    ) -> None:
        """
        One update on the learner's rollout buffer.

        :param rollout: the whole buffer as one batch (``next(rollout_buffer.get(None))``) if the caller fetched
            it already; None: fetch it here
        :param penalty: a differentiable penalty subtracted from the policy objective (None: none)
        :param progress_remaining: the training progress (1 to 0) for the learning-rate schedules; None: the
            learner's own (set by its ``learn``)
        """
        if progress_remaining is not None:
            self._current_progress_remaining = progress_remaining
        if rollout is None and self.uses_whole_batch:
            rollout = next(self.rollout_buffer.get(batch_size=None))
        self._update(rollout, penalty)

    def _update(self, rollout: RolloutBufferSamples | None, penalty: PenaltyCallback | None) -> None:
        """
        The algorithm's update on its buffer, with the penalty in its policy objective.

        :param rollout: the whole buffer as one batch (None only if ``uses_whole_batch`` is False)
        :param penalty: the penalty callback (None: none)
        """
        raise NotImplementedError

    def fit_critic(self) -> float:
        """
        Regress the critic on the buffer's returns (learners with ``separate_critic`` only).

        :return: the mean minibatch loss
        """
        raise NotImplementedError(f"{type(self).__name__} fits its critic inside its update (separate_critic=False)")

    @property
    def critic_epochs(self) -> int:
        """Passes over the buffer of :meth:`fit_critic` (learners with ``separate_critic`` only)."""
        raise NotImplementedError(f"{type(self).__name__} has no separate critic regression")

    @property
    def critic_batch_size(self) -> int:
        """Minibatch size of :meth:`fit_critic` (learners with ``separate_critic`` only)."""
        raise NotImplementedError(f"{type(self).__name__} has no separate critic regression")

    def record_episodes(self, infos: list[dict[str, Any]], dones: np.ndarray) -> None:
        """
        Record the episode returns, lengths and successes of the learner's slots (SB3's episode statistics).

        :param infos: the step's infos of the learner's slots
        :param dones: the step's dones of the learner's slots
        """
        self._update_info_buffer(infos, dones)

    def start_rollout(self) -> None:
        """Get ready for a rollout of DnC's loop: the policy in evaluation mode, the buffer emptied."""
        self.policy.set_training_mode(False)
        self.rollout_buffer.reset()

    def add_step(self, observations: Any, actions: np.ndarray, rewards: np.ndarray, episode_starts: np.ndarray,
                 values: th.Tensor, log_probs: th.Tensor, dones: np.ndarray, infos: list[dict[str, Any]],
                 gamma: float) -> None:
        """
        Record one step of the learner's slots in its buffer and episode statistics; the value of a time-limit
        cut's terminal state is added to its reward (:func:`bootstrap_truncated`).

        :param observations: the observations the actions were taken in
        :param actions: the actions (as the policy sampled them)
        :param rewards: the rewards
        :param episode_starts: whether each observation starts an episode
        :param values: the critic's values of the observations
        :param log_probs: the actions' log-probabilities
        :param dones: the step's dones
        :param infos: the step's infos
        :param gamma: the discount of the bootstrap
        """
        self.record_episodes(infos, dones)
        rewards = bootstrap_truncated(self.policy, gamma, rewards, dones, infos)
        self.rollout_buffer.add(observations, actions, rewards, episode_starts, values, log_probs)

    def finish_rollout(self, last_observations: th.Tensor | dict[str, th.Tensor], dones: np.ndarray) -> None:
        """The returns and advantages of the buffer, from the critic's values of the states the rollout ends in."""
        with th.no_grad():
            last_values = self.policy.predict_values(last_observations)
        self.rollout_buffer.compute_returns_and_advantage(last_values=last_values, dones=dones)

    def clear_episodes(self) -> None:
        """Forget the recorded episodes (a new ``learn`` without continuing the timestep count)."""
        self.ep_info_buffer.clear()
        self.ep_success_buffer.clear()


def foreach_steps(optimizer: th.optim.Optimizer) -> None:
    """
    Let an optimizer that takes the option (Adam, RMSprop) step all its tensors in one foreach call, unless it was
    told otherwise: on CPU torch's default is a loop over the tensors, the same arithmetic to the bit at several
    times the calls (a local learner's minibatch steps are many and small).

    :param optimizer: the optimizer; its parameter groups' ``foreach`` is set where it is None (torch's "default")
    """
    for group in optimizer.param_groups:
        if "foreach" in group and group["foreach"] is None:
            group["foreach"] = True


def _refuse_unsupported(learner: str, kwargs: dict[str, Any]) -> None:
    """Refuse the options of the extended algorithm that a local learner does not carry over."""
    if kwargs.get("use_sde", False):
        raise ValueError(f"{learner} does not support gSDE (use_sde=True): its penalties and DnC's batched rollouts "
                         "assume state-independent Gaussian noise; expected use_sde=False")
    if kwargs.get("rollout_buffer_class") not in SUPPORTED_BUFFERS:
        raise ValueError(f"{learner} supports SB3's RolloutBuffer and DictRolloutBuffer (chosen by default), "
                         f"got rollout_buffer_class={kwargs['rollout_buffer_class']!r}")


#: the local learners ``DnC(local_learner=name)`` builds, by name; each built-in registers itself in its module
LOCAL_LEARNERS: dict[str, type[LocalLearner]] = {}


def register_local_learner(name: str, learner_class: type[LocalLearner]) -> None:
    """
    Make ``DnC(local_learner=name)`` build ``learner_class`` for every context.

    :param name: the learner's name
    :param learner_class: a subclass of :class:`LocalLearner`
    """
    if not (isinstance(learner_class, type) and issubclass(learner_class, LocalLearner)):
        raise TypeError(f"local learner {name!r}: expected a subclass of LocalLearner, got {learner_class!r}")
    LOCAL_LEARNERS[name] = learner_class


def get_local_learner(spec: str | type[LocalLearner]) -> type[LocalLearner]:
    """
    The learner class of a registered name or of a :class:`LocalLearner` subclass.

    :param spec: a key of :data:`LOCAL_LEARNERS` ("trpo", "ppo", "a2c", ...), or a learner class
    :return: the learner class
    """
    if isinstance(spec, type) and issubclass(spec, LocalLearner):
        return spec
    if isinstance(spec, str) and spec in LOCAL_LEARNERS:
        return LOCAL_LEARNERS[spec]
    raise ValueError(f"Unknown local learner {spec!r}; expected one of {sorted(LOCAL_LEARNERS)} "
                     "or a subclass of sb3_dnc.dnc.local_learner.LocalLearner")


def local_learner_name(spec: str | type[LocalLearner]) -> str | None:
    """The registered name of a learner (None: an unregistered class)."""
    if isinstance(spec, str):
        return spec
    return next((name for name, cls in LOCAL_LEARNERS.items() if cls is spec), None)


def constructor_parameters(algorithm: type) -> set[str]:
    """
    The keyword arguments an algorithm class accepts, following ``**kwargs`` up the class hierarchy.

    :param algorithm: the algorithm class (e.g. a learner or a DnC variant whose ``__init__`` forwards ``**kwargs``)
    :return: parameter names (without ``self``, ``env`` and ``_init_setup_model``)
    """
    names: set[str] = set()
    for klass in algorithm.__mro__:
        if "__init__" not in klass.__dict__:
            continue
        parameters = inspect.signature(klass.__dict__["__init__"]).parameters.values()
        names |= {p.name for p in parameters if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            break
    return names - {"self", "env", "_init_setup_model"}


def check_learner_kwargs(learner_class: type[LocalLearner], kwargs: dict[str, Any], where: str) -> None:
    """
    Refuse hyperparameters a learner's constructor does not take, naming where they were given.

    :param learner_class: the learner class
    :param kwargs: the hyperparameters
    :param where: the argument that carried them (``local_kwargs``, ``central_rl``)
    """
    unknown = sorted(set(kwargs) - constructor_parameters(learner_class))
    if unknown:
        raise ValueError(f"{', '.join(unknown)} in {where}: not hyperparameters of the {learner_class.__name__} learner "
                         f"(it takes {', '.join(sorted(constructor_parameters(learner_class) - {'policy'}))})")


def bootstrap_truncated(policy: ActorCriticPolicy, gamma: float, rewards: np.ndarray, dones: np.ndarray,
                        infos: list[dict[str, Any]]) -> np.ndarray:
    """
    The rewards with gamma * V(terminal state) added where a time limit cut the episode (as SB3 does), all cut
    slots in one forward: with thousands of slots whose time limits fall on the same step, one forward per slot
    would cost more than the step.

    :param policy: the policy whose critic values the terminal states
    :param gamma: the discount
    :param rewards: the step's rewards of the policy's slots
    :param dones: their dones
    :param infos: their infos
    """
    rewards = rewards.copy()
    cut = [idx for idx in np.flatnonzero(dones).tolist()
           if infos[idx].get("terminal_observation") is not None and infos[idx].get("TimeLimit.truncated", False)]
    if cut:
        terminals = stack_observations([infos[idx]["terminal_observation"] for idx in cut])
        with th.no_grad():
            values = policy.predict_values(policy.obs_to_tensor(terminals)[0]).flatten()
        # the value rounded to the rewards' dtype before the sum, as a Python scalar added to one entry is
        rewards[cut] += (gamma * values.cpu().numpy().astype(np.float64)).astype(rewards.dtype)
    return rewards
