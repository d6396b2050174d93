"""Contexts: a partition of the initial-state distribution and the restriction of a VecEnv to it.

Paper, Section 4.2 and Appendix C: initial states are sampled from the task and clustered with k-means;
context omega_i is the Voronoi cell of centre c_i, ``omega_i = argmin_i ||c_i - s_0||^2``, and rho(omega_i) is
the probability of that cell. Each VecEnv slot then only starts episodes in its own context (rejection
sampling on reset), which is the context-restricted MDP M_omega of Section 4.1.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, nullcontext
from functools import lru_cache
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from sklearn.cluster import KMeans
from sklearn.preprocessing import StandardScaler
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from sb3_dnc.dnc.observations import all_finite, index_observations, stack_observations

Observations = np.ndarray | dict[str, np.ndarray]
# None (whole flattened observation), observation indices, Dict keys, or a callable observations -> features
FeatureSpec = None | Sequence[int] | Sequence[str] | Callable[[Observations], np.ndarray]
#: a start condition: (slots (k,), previews of their candidate starts (k, obs dim)) -> which may stand, (k,) bool
StartCondition = Callable[[np.ndarray, np.ndarray], np.ndarray]


@runtime_checkable
class ScreenedStarts(Protocol):
    """
    A VecEnv that screens its slots' starts before it simulates them: what :class:`ContextRestrictedVecEnv`
    hands its test of a start's context to, so that most rejected starts cost array operations instead of a
    simulated reset. The project's batched VecEnv (``dnc_envs.batched.BatchedVecEnv``) is one; any VecEnv with
    this method is (``isinstance`` checks that the method is there; a subclass that sets ``condition_starts =
    None`` withdraws it).

    ``condition_starts(condition, max_draws)`` applies to every later start of a slot (reset, automatic reset,
    ``env_method("reset")``): the slot previews a candidate start (its observation as far as it is known before
    the physics runs, NaN elsewhere) and, while ``condition`` rejects it, draws another as a rejected reset
    would have, at most ``max_draws`` candidates in all, the last one taken regardless; only that one is
    simulated. ``condition`` None stops the screening. The restriction still checks the observations it gets
    and redraws what the screening let through in a wrong context, so screening saves work and changes no
    episode.
    """

    def condition_starts(self, condition: StartCondition | None, max_draws: int = 1) -> None:
        """
        Screen every later start on ``condition`` (None: no screening).

        :param condition: (slots (k,), previews (k, obs dim)) -> accepted (k,) bool; it accepts a candidate it
            cannot judge from the known entries
        :param max_draws: the most candidates a slot draws in one start (>= 1)
        """


def screened_starts(venv: VecEnv) -> ScreenedStarts | None:
    """
    The VecEnv of a wrapper chain that screens starts (:class:`ScreenedStarts`): the outermost one that does,
    looked for through ``VecEnvWrapper`` levels (``VecMonitor``...); None where none does.

    :param venv: the top of the chain
    """
    while not isinstance(venv, ScreenedStarts):
        if not isinstance(venv, VecEnvWrapper):
            return None
        venv = venv.venv
    return venv


def flatten_observations(observations: Observations, observation_space: spaces.Space) -> np.ndarray:
    """
    Flatten a batch of observations to shape (n, d), Dict entries concatenated in the space's key order.

    :param observations: batch of observations (an array, or a dict of arrays for a Dict space)
    :param observation_space: the environment's observation space
    :return: float64 array of shape (n, d)
    """
    if isinstance(observation_space, spaces.Dict):
        parts = [np.asarray(observations[key]) for key in observation_space.spaces]
        n = len(parts[0])
        return np.concatenate([part.reshape(n, -1) for part in parts], axis=1).astype(np.float64)
    observations = np.asarray(observations, dtype=np.float64)  # no copy of float64 observations
    return observations.reshape(len(observations), -1)


def select_features(observations: Observations, observation_space: spaces.Space, features: FeatureSpec) -> np.ndarray:
    """
    The features a partition clusters on, shape (n, d).

    :param observations: batch of observations
    :param observation_space: the environment's observation space
    :param features: see :data:`FeatureSpec`
    :return: float64 array of shape (n, d)
    """
    if features is None:
        return flatten_observations(observations, observation_space)
    if callable(features):
        selected = np.asarray(features(observations), dtype=np.float64)
        return selected.reshape(len(selected), -1)
    features = list(features)
    if all(isinstance(key, str) for key in features):
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(f"Feature keys {features} need a Dict observation space, got {observation_space}")
        unknown = [key for key in features if key not in observation_space.spaces]
        if unknown:
            raise ValueError(f"Unknown observation keys {unknown}; expected some of {list(observation_space.spaces)}")
        sub_space = spaces.Dict({key: observation_space.spaces[key] for key in features})
        return flatten_observations({key: observations[key] for key in features}, sub_space)
    flat = flatten_observations(observations, observation_space)
    return flat[:, _feature_indices(tuple(features), flat.shape[1])]


@lru_cache(maxsize=64)
def _feature_indices(features: tuple[int, ...], width: int) -> np.ndarray:
    """Feature indices as an array, checked against the observation width once (the redraws select every round)."""
    indices = np.asarray(features, dtype=int)
    if indices.size == 0 or indices.min() < -width or indices.max() >= width:
        raise ValueError(f"Feature indices {list(features)} are out of range for observations of size {width}")
    indices.flags.writeable = False  # shared by every call
    return indices


class ContextPartition:
    """
    A partition of initial states into ``n_contexts`` contexts, with the context weights rho.

    Subclasses implement :meth:`assign_features`. Calling the partition on a batch of observations returns
    their context ids.

    :param observation_space: the environment's observation space
    :param n_contexts: number of contexts
    :param features: what to cluster on or assign from, see :data:`FeatureSpec`
    """

    def __init__(self, observation_space: spaces.Space, n_contexts: int, features: FeatureSpec = None) -> None:
        if n_contexts < 1:
            raise ValueError(f"n_contexts must be >= 1, got {n_contexts}")
        self.observation_space = observation_space
        self.n_contexts = n_contexts
        self.features = features
        self.weights = np.full(n_contexts, 1.0 / n_contexts)

    def assign_features(self, features: np.ndarray) -> np.ndarray:
        """Context ids (int array of shape (n,)) of a batch of feature rows."""
        raise NotImplementedError

    def __call__(self, observations: Observations) -> np.ndarray:
        """Context ids of a batch of observations."""
        return self.assign_features(select_features(observations, self.observation_space, self.features))

    def assign_known(self, observations: Observations) -> np.ndarray:
        """
        Context ids of the observations whose features are all known (finite), -1 for the others: how a start's
        preview (NaN where an entry needs the physics) is judged before it is simulated.

        :param observations: batch of observations, possibly with NaN entries
        :return: int array of shape (n,)
        """
        if callable(self.features):  # a user's feature function may hide unknown entries: not judged
            return np.full(len(flatten_observations(observations, self.observation_space)), -1)
        features = select_features(observations, self.observation_space, self.features)
        ids = np.full(len(features), -1)
        known = np.isfinite(features).all(axis=1)
        if known.any():
            ids[known] = self.assign_features(features[known])
        return ids

    def fit(self, initial_observations: Observations) -> ContextPartition:
        """
        Estimate rho(omega_i) as the frequency of each context among sampled initial observations.

        :param initial_observations: batch of initial observations
        :return: self
        """
        ids = self(initial_observations)
        counts = np.bincount(ids, minlength=self.n_contexts)
        if len(counts) > self.n_contexts or ids.min() < 0:
            raise ValueError(f"The partition returned context ids outside [0, {self.n_contexts})")
        empty = np.flatnonzero(counts == 0)
        if empty.size:
            raise ValueError(
                f"Context(s) {empty.tolist()} received none of the {len(ids)} sampled initial states: "
                "their cells cannot be reached; use fewer contexts or another partition"
            )
        self.weights = counts / counts.sum()
        return self


class KMeansPartition(ContextPartition):
    """
    k-means partition of standardized features (paper, Appendix C), fitted with scikit-learn.

    :param observation_space: the environment's observation space
    :param n_contexts: number of clusters k
    :param features: what to cluster on, see :data:`FeatureSpec`
    :param seed: random state of k-means, for reproducible partitions
    """

    def __init__(
        self, observation_space: spaces.Space, n_contexts: int, features: FeatureSpec = None, seed: int | None = None
    ) -> None:
        super().__init__(observation_space, n_contexts, features)
        self.scaler = StandardScaler()
        self.kmeans = KMeans(n_clusters=n_contexts, n_init=10, random_state=seed)

    def fit(self, initial_observations: Observations) -> KMeansPartition:
        features = select_features(initial_observations, self.observation_space, self.features)
        n_distinct = len(np.unique(features, axis=0))
        if self.n_contexts > n_distinct:
            raise ValueError(
                f"n_contexts={self.n_contexts} is more than the {n_distinct} distinct initial states sampled; "
                f"expected at most {n_distinct} contexts (or features that vary more)"
            )
        self.kmeans.fit(self.scaler.fit_transform(features))
        return super().fit(initial_observations)

    @property
    def centers(self) -> np.ndarray:
        """Cluster centres c_i in (unstandardized) feature space."""
        return self.scaler.inverse_transform(self.kmeans.cluster_centers_)

    def assign_features(self, features: np.ndarray) -> np.ndarray:
        # omega = argmin_i ||c_i - s_0||^2 in standardized space; computed directly because
        # KMeans.predict's per-call overhead (milliseconds) would sit on every reset of the rollout loop
        scaled = (features - self.scaler.mean_) / self.scaler.scale_
        centres = self.kmeans.cluster_centers_
        return np.argmin(((scaled[:, None, :] - centres[None, :, :]) ** 2).sum(axis=-1), axis=1)


class GridPartition(ContextPartition):
    """
    Manual grid partition (paper, Appendix C): split each chosen axis of stochasticity at a threshold.

    With axes ``((i0, t0), (i1, t1))`` a state's context is ``[obs[i0] > t0] + 2 * [obs[i1] > t1]``, a 2 x 2 grid.

    :param observation_space: the environment's observation space
    :param axes: (flattened observation index, split value) pairs
    """

    def __init__(self, observation_space: spaces.Space, axes: Sequence[tuple[int, float]]) -> None:
        if len(axes) < 1:
            raise ValueError("GridPartition needs at least one (index, split value) axis")
        self.axes = [(int(index), float(split)) for index, split in axes]
        super().__init__(observation_space, 2 ** len(self.axes), [index for index, _ in self.axes])

    def assign_features(self, features: np.ndarray) -> np.ndarray:
        splits = np.array([split for _, split in self.axes])
        bits = (features > splits).astype(int)
        return bits @ (2 ** np.arange(len(self.axes)))


class FunctionPartition(ContextPartition):
    """
    A user-given partition: a callable from a batch of observations to context ids.

    :param observation_space: the environment's observation space
    :param n_contexts: number of contexts the callable returns ids for
    :param assign: callable observations -> int array of context ids in ``[0, n_contexts)``
    """

    def __init__(
        self, observation_space: spaces.Space, n_contexts: int, assign: Callable[[Observations], np.ndarray]
    ) -> None:
        super().__init__(observation_space, n_contexts)
        self.assign = assign

    def __call__(self, observations: Observations) -> np.ndarray:
        return np.asarray(self.assign(observations), dtype=int).reshape(-1)

    def assign_known(self, observations: Observations) -> np.ndarray:
        # the callable may not tell unknown entries: no preview is judged
        return np.full(len(np.asarray(observations)), -1)


# None (k-means), "grid" (the env's declared grid), a partition, or a callable from observations to context ids
PartitionSpec = None | str | ContextPartition | Callable[[Observations], np.ndarray]


def build_partition(
    spec: PartitionSpec,
    venv: VecEnv,
    n_contexts: int,
    context_features: FeatureSpec | str = "auto",
    n_samples: int = 10_000,
    seed: int | None = None,
) -> ContextPartition:
    """
    The partition a spec names, fitted (with rho) on initial states sampled from the environment.

    :param spec: None for k-means on ``context_features``; "grid" for the manual grid the env declares
        (``context_grid``); a :class:`ContextPartition`; or a callable from observations to context ids
    :param venv: the environment, possibly wrapped and restricted (the raw VecEnv below is sampled)
    :param n_contexts: the number of contexts the partition must have
    :param context_features: what k-means clusters on: "auto" (the env's declared ``context_features`` if it
        has them, else the whole observation), or a :data:`FeatureSpec`
    :param n_samples: initial states sampled to fit the partition and estimate rho
    :param seed: seed of k-means and of the sampled resets
    :return: the fitted partition
    """
    raw_env = unrestricted(venv)
    observation_space = raw_env.observation_space
    if spec is None:
        if isinstance(context_features, str) and context_features == "auto":
            context_features = declared_attribute(raw_env, "context_features")
        partition = KMeansPartition(observation_space, n_contexts, context_features, seed)
    elif isinstance(spec, str) and spec == "grid":
        axes = declared_attribute(raw_env, "context_grid")
        if axes is None:
            raise ValueError("partition='grid' needs the env to declare `context_grid` (two (observation index, "
                             "threshold) axes); this env declares none (its initial states may have no two "
                             "independent axes: see the task's docs); use partition=None (k-means on the context "
                             "features), a ContextPartition or a callable instead")
        partition = GridPartition(observation_space, axes)
    elif isinstance(spec, ContextPartition):
        partition = spec
    elif callable(spec):
        partition = FunctionPartition(observation_space, n_contexts, spec)
    else:
        raise ValueError(f"partition must be None, 'grid', a ContextPartition or a callable, got {spec!r}")
    if partition.n_contexts != n_contexts:
        raise ValueError(f"The partition has {partition.n_contexts} contexts but n_contexts={n_contexts}")
    restriction = find_restriction(venv)
    # a restricted VecEnv may screen its starts: sample the whole distribution with the restriction lifted
    with restriction.lifted() if restriction is not None else nullcontext():
        return partition.fit(sample_initial_observations(raw_env, n_samples, seed))


def declared_attribute(venv: VecEnv, name: str) -> Any:
    """
    An attribute the task declares on its environments (``context_features``, ``context_grid``), or None.

    Asked with ``has_attr`` first: under ``SubprocVecEnv`` a ``get_attr`` of a missing attribute kills the
    worker process.

    :param venv: the environment
    :param name: the attribute's name
    :return: its value in the first environment, or None where the environments do not declare it
    """
    if not venv.has_attr(name):
        return None
    return venv.get_attr(name, indices=[0])[0]


def sample_initial_observations(venv: VecEnv, n_samples: int, seed: int | None = None) -> Observations:
    """
    Draw ``n_samples`` initial observations by resetting the VecEnv's sub-environments.

    The resets go through ``env_method`` so they reach the raw environments below any observation
    normalization, which is where contexts are defined.

    :param venv: the (unrestricted) vectorized environment
    :param n_samples: number of initial observations
    :param seed: seeds sub-environment k with ``seed + k`` at its first reset, for a reproducible sample
    :return: batch of raw initial observations
    """
    observations: list[Any] = []
    if seed is not None:
        for k in range(venv.num_envs):
            ((observation, _),) = venv.env_method("reset", seed=seed + k, indices=[k])
            observations.append(observation)
    while len(observations) < n_samples:
        observations.extend(obs for obs, _ in venv.env_method("reset"))
    batch = stack_observations(observations[:n_samples])
    finite = all_finite(batch)
    if not finite.all():
        raise ValueError(
            f"{int((~finite).sum())} of the {n_samples} sampled initial observations are not finite (NaN or "
            "infinity); expected finite observations from the environment's reset"
        )
    return batch


class ContextRestrictedVecEnv(VecEnv):
    """
    Ties each slot of a VecEnv to a context: a slot starts episodes only in its context.

    After every reset of slots, whether by :meth:`reset` or by the VecEnv's automatic reset at the end of an
    episode, their initial observations are classified; while some lie in another context those slots'
    environments are reset again (rejection sampling), all of them in one ``env_method("reset")`` call per
    round, each slot at most ``max_resets`` times. Where the VecEnv screens starts before simulating them
    (:class:`ScreenedStarts`, as the project's batched VecEnv does on its tasks' previews), the restriction hands it
    the test, so that most rejected starts cost array operations only; the observations are checked as before,
    and rounds redraw whatever the screening let through in a wrong context.

    It also stops at the first non-finite observation or reward with an error naming the context, the slot
    and the step, before anything above it (``VecNormalize``'s statistics, the rollout buffers, the policies)
    sees the value. SB3's ``VecCheckNan`` would detect it too, but cannot say which slot (so which context).

    It delegates everything else to the VecEnv it restricts. It is deliberately not a ``VecEnvWrapper``: it
    sits below ``VecNormalize`` (contexts are defined on raw observations), and SB3's
    ``sync_envs_normalization`` (``EvalCallback``) walks the training and evaluation wrapper chains in
    lockstep, so an extra wrapper level would break evaluation against an unrestricted eval env.

    :param venv: the vectorized environment whose slots are restricted
    :param partition: the context partition
    :param slot_contexts: context id of each slot
    :param max_resets: bound on the rejection-sampling tries for one initial state
    """

    def __init__(
        self, venv: VecEnv, partition: ContextPartition, slot_contexts: Sequence[int], max_resets: int = 1000
    ) -> None:
        self.venv = venv
        super().__init__(venv.num_envs, venv.observation_space, venv.action_space)
        self.restrict(partition, slot_contexts, max_resets)
        self.n_steps = 0  # VecEnv steps taken, for the error messages

    def restrict(self, partition: ContextPartition, slot_contexts: Sequence[int], max_resets: int) -> None:
        """
        Set the partition, the context of each slot and the bound on rejection-sampling resets.

        :param partition: the context partition
        :param slot_contexts: context id of each slot
        :param max_resets: bound on the rejection-sampling tries for one initial state (>= 1)
        """
        if len(slot_contexts) != self.num_envs:
            raise ValueError(f"Expected one context per slot ({self.num_envs}), got {len(slot_contexts)}")
        if max_resets < 1:
            raise ValueError(f"max_context_resets must be >= 1, got {max_resets!r}")
        self.partition = partition
        self.slot_contexts = np.asarray(slot_contexts, dtype=int)
        self.max_resets = max_resets
        self.active = True
        self._screen_starts(True)

    def _screen_starts(self, on: bool) -> None:
        """Hand the VecEnv the test of a start's context (or withdraw it), where it screens starts."""
        screening = screened_starts(self.venv)
        if screening is not None:
            screening.condition_starts(self._accepts if on else None, self.max_resets)

    def _accepts(self, slots: np.ndarray, previews: np.ndarray) -> np.ndarray:
        """Which candidate starts may stand: in their slot's context, or not judged from their previews."""
        ids = self.partition.assign_known(previews)
        return (ids < 0) | (ids == self.slot_contexts[slots])

    @contextmanager
    def lifted(self) -> Iterator[None]:
        """
        Within the block every slot starts episodes on the full task distribution (no rejection sampling):
        the central policy's own rollouts. The finiteness checks stay on.
        """
        self.active = False
        self._screen_starts(False)
        try:
            yield
        finally:
            self.active = True
            self._screen_starts(True)

    def reset(self) -> VecEnvObs:
        observations = self.venv.reset()
        self.reset_infos = self.venv.reset_infos
        self._check_finite(observations, "the reset")
        return self._restrict(observations, np.ones(self.num_envs, dtype=bool))

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        self.n_steps += 1
        when = f"step {self.n_steps}"
        self._check_finite(observations, when, rewards=rewards)
        for slot in np.flatnonzero(dones):
            if "terminal_observation" in infos[slot]:
                self._check_finite(stack_observations([infos[slot]["terminal_observation"]]), when, slots=[slot])
        return self._restrict(observations, dones), rewards, dones, infos

    def _check_finite(
        self, observations: VecEnvObs, when: str, rewards: np.ndarray | None = None, slots: Sequence[int] | None = None
    ) -> None:
        """Raise at the first non-finite observation or reward; ``slots`` is the slot of each row (default: all)."""
        if not isinstance(observations, dict) and np.isfinite(observations).all() and (
            rewards is None or np.isfinite(rewards).all()
        ):
            return  # the common case in one pass; the rows are found below only for the error
        bad_observations = ~all_finite(observations)
        bad = bad_observations if rewards is None else bad_observations | ~np.isfinite(rewards)
        if not bad.any():
            return
        row = int(np.flatnonzero(bad)[0])
        slot = int(np.arange(self.num_envs)[row] if slots is None else slots[row])
        what = "observation" if bad_observations[row] else "reward"
        raise ValueError(
            f"The environment returned a non-finite {what} (NaN or infinity) in context {self.slot_contexts[slot]}, "
            f"slot {slot}, at {when} of the VecEnv; training stopped before the value reached the policies. "
            "Expected finite observations and rewards: check the environment's dynamics and its reset"
        )

    def _restrict(self, observations: VecEnvObs, started: np.ndarray) -> VecEnvObs:
        """
        Redraw the initial observations of the slots in ``started`` until each lies in its slot's context.

        Every slot still in a wrong context is reset in one ``env_method`` call per round and all are assigned
        in one partition call, so a round costs one batched reset (in the project's batched VecEnv) whatever the
        number of slots. A slot leaves the rounds once right, so all slots left after ``r`` rounds have been
        redrawn ``r`` times: the bound ``max_resets`` holds per slot. The rounds reset without the VecEnv's
        screening (which let these starts through: unjudged, or out of draws), so they are the plain rejection
        sampling.
        """
        slots = np.flatnonzero(started)
        if slots.size == 0 or not self.active:
            return observations
        wrong = slots[self._wrong(index_observations(observations, slots), slots)]
        if wrong.size == 0:
            return observations
        self._screen_starts(False)  # the rounds: plain resets, each slot at most max_resets
        try:
            for _ in range(self.max_resets):
                redrawn = self._redraw(wrong)
                _put(observations, wrong, redrawn)
                wrong = wrong[self._wrong(redrawn, wrong)]
                if wrong.size == 0:
                    return observations
            raise self._unreachable(int(wrong[0]))
        finally:
            self._screen_starts(True)

    def _wrong(self, observations: VecEnvObs, slots: np.ndarray) -> np.ndarray:
        """Which of ``slots`` (whose observations these are) lie outside their context, (k,) bool."""
        return self.partition(observations) != self.slot_contexts[slots]

    def _redraw(self, slots: np.ndarray) -> VecEnvObs:
        """Reset some slots' environments in one call: their new initial observations, checked finite."""
        results = self.venv.env_method("reset", indices=slots.tolist())
        batch = stack_observations([observation for observation, _ in results])
        self._check_finite(batch, "a rejection-sampling reset", slots=slots)
        return batch

    def _unreachable(self, slot: int) -> RuntimeError:
        """The error of a slot that found no initial state in its context in ``max_resets`` redraws."""
        context = self.slot_contexts[slot]
        return RuntimeError(
            f"Could not draw an initial state in context {context} after {self.max_resets} resets of slot {slot} "
            f"(estimated rho={self.partition.weights[context]:.4g}); the cell is (nearly) unreachable: use fewer "
            "contexts or another partition (or raise max_context_resets)"
        )

    # everything else is the restricted VecEnv's
    def close(self) -> None:
        self.venv.close()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        return self.venv.seed(seed)

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        self.venv.set_options(options)

    def render(self, mode: str | None = None) -> np.ndarray | None:
        return self.venv.render(mode=mode)

    def get_images(self) -> Sequence[np.ndarray | None]:
        return self.venv.get_images()

    def has_attr(self, attr_name: str) -> bool:
        return self.venv.has_attr(attr_name)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self.venv.get_attr(attr_name, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self.venv.set_attr(attr_name, value, indices)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self.venv.env_method(method_name, *method_args, indices=indices, **method_kwargs)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self.venv.env_is_wrapped(wrapper_class, indices)

    def __getattr__(self, name: str) -> Any:
        if name == "venv":  # not set yet (e.g. while unpickling)
            raise AttributeError(name)
        return getattr(self.venv, name)


def _put(observations: VecEnvObs, slots: np.ndarray, batch: VecEnvObs) -> None:
    """Write a batch of observations into the rows ``slots`` of another, in place."""
    if isinstance(observations, dict):
        for key, value in observations.items():
            value[slots] = batch[key]
    else:
        observations[slots] = batch


def restrict_to_contexts(
    venv: VecEnv, partition: ContextPartition, slot_contexts: Sequence[int], max_resets: int = 1000
) -> VecEnv:
    """
    Restrict the innermost VecEnv of a wrapper chain to contexts, keeping the wrappers above it.

    The restriction must see raw observations, so under ``VecNormalize`` (as rl-zoo3 hands it) it is inserted
    below the normalization. An existing restriction is updated in place instead of being stacked.

    :param venv: vectorized environment, possibly wrapped
    :param partition: the context partition
    :param slot_contexts: context id of each slot
    :param max_resets: bound on the rejection-sampling tries for one initial state
    :return: the environment to use (the same wrapper chain)
    """
    if isinstance(venv, ContextRestrictedVecEnv):
        venv.restrict(partition, slot_contexts, max_resets)
        return venv
    if isinstance(venv, VecEnvWrapper):
        venv.venv = restrict_to_contexts(venv.venv, partition, slot_contexts, max_resets)
        return venv
    return ContextRestrictedVecEnv(venv, partition, slot_contexts, max_resets)


def find_restriction(venv: VecEnv) -> ContextRestrictedVecEnv | None:
    """The context restriction in a wrapper chain (None: the chain has none)."""
    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    return venv if isinstance(venv, ContextRestrictedVecEnv) else None


def unrestricted(venv: VecEnv) -> VecEnv:
    """The innermost VecEnv below any wrappers and restriction (for sampling initial states)."""
    while isinstance(venv, VecEnvWrapper | ContextRestrictedVecEnv):
        venv = venv.venv
    return venv
