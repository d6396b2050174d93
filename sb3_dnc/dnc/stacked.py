"""All local policies in one batched network: the rollout forward of every context in one pass, and the
critics of every context fitted together (beside the policy updates)."""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import TYPE_CHECKING

import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.distributions import CategoricalDistribution, DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs
from torch import nn

from sb3_dnc.dnc.policies import gaussian_log_std
from sb3_dnc.dnc.threads import usable_cpus

if TYPE_CHECKING:
    from sb3_dnc.dnc.local_learner import LocalLearner

# (actions of all slots in slot order, values (n_contexts, n), log-probabilities (n_contexts, n))
RolloutOutputs = tuple[th.Tensor, th.Tensor, th.Tensor]


def _has_parameters(module: nn.Module) -> bool:
    return any(True for _ in module.parameters())


def _features(policy: ActorCriticPolicy, observations: PyTorchObs) -> th.Tensor:
    """The features of a policy with parameter-free extractors (a separate actor and critic extractor agree)."""
    features = policy.extract_features(observations)
    return features[0] if isinstance(features, tuple) else features


def stackable(policies: Sequence[ActorCriticPolicy]) -> bool:
    """Whether policies are plain MLP actor-critics that :class:`StackedPolicies` and :class:`StackedCritics` take."""
    policy = policies[0]
    layers = [*policy.mlp_extractor.policy_net, *policy.mlp_extractor.value_net]
    return (
        not _has_parameters(policy.features_extractor)
        and not _has_parameters(policy.pi_features_extractor)
        and not _has_parameters(policy.vf_features_extractor)
        and all(isinstance(layer, nn.Linear) or not _has_parameters(layer) for layer in layers)
        and isinstance(policy.action_dist, DiagGaussianDistribution | CategoricalDistribution)
        and not policy.squash_output
    )


class StackedLayer:
    """
    One layer of every local network: stacked Linear weights applied with one ``baddbmm``, or a parameter-free module.

    :param modules: the layer of each network, one per context
    :param trainable: make the stacked weights leaf tensors that take gradients (for :class:`StackedCritics`)
    """

    def __init__(self, modules: Sequence[nn.Module], trainable: bool = False) -> None:
        first = modules[0]
        self.modules = list(modules)
        self.module = None if isinstance(first, nn.Linear) else first
        if self.module is None:
            self.weight = th.stack([m.weight.detach().T for m in modules]).requires_grad_(trainable)  # (n, in, out)
            self.bias = th.stack([m.bias.detach() for m in modules]).unsqueeze(1).requires_grad_(trainable)  # (n, 1, out)

    def __call__(self, x: th.Tensor) -> th.Tensor:
        return self.module(x) if self.module is not None else th.baddbmm(self.bias, x, self.weight)


class StackedPolicies:
    """
    The local policies of all contexts evaluated together: per context the same actions, values and
    log-probabilities as ``policy(obs)``, in one batched matrix product per layer instead of one forward
    per context. Built from the parameters at the start of a rollout (they do not change during it).

    Use :meth:`build`, which returns None for policies it cannot stack (a features extractor with
    parameters, layers other than Linear and parameter-free modules, other distributions).

    :param policies: the local policies, one per context
    """

    def __init__(self, policies: Sequence[ActorCriticPolicy]) -> None:
        self.template = policies[0]
        self.n_contexts = len(policies)
        self.actor = [StackedLayer(layers) for layers in zip(*(p.mlp_extractor.policy_net for p in policies))]
        self.actor.append(StackedLayer([p.action_net for p in policies]))
        self.critic = [StackedLayer(layers) for layers in zip(*(p.mlp_extractor.value_net for p in policies))]
        self.critic.append(StackedLayer([p.value_net for p in policies]))
        self.gaussian = isinstance(self.template.action_dist, DiagGaussianDistribution)
        if self.gaussian:
            # the log-std each distribution uses (floored where the policy has a min_std)
            log_std = th.stack([gaussian_log_std(p).detach() for p in policies]).unsqueeze(1)  # (n_contexts, 1, act)
            self.std = log_std.exp()
            # log N(mean + std * z; mean, std) summed over dimensions = -|z|^2 / 2 + this constant
            self.log_prob_constant = -(log_std.sum(-1) + 0.5 * log_std.shape[-1] * math.log(2 * math.pi))

    @classmethod
    def build(cls, policies: Sequence[ActorCriticPolicy]) -> StackedPolicies | None:
        """The stacked policies, or None if their architecture is not a plain MLP actor-critic."""
        return cls(policies) if stackable(policies) else None

    def _run(self, layers: list[StackedLayer], x: th.Tensor) -> th.Tensor:
        for layer in layers:
            x = layer(x)
        return x

    def __call__(self, observations: PyTorchObs) -> RolloutOutputs:
        """
        :param observations: observations of all slots, slot-ordered in consecutive blocks per context
        :return: sampled actions, values and log-probabilities
        """
        features = _features(self.template, observations)
        features = features.reshape(self.n_contexts, -1, features.shape[-1])
        values = self._run(self.critic, features).squeeze(-1)
        head = self._run(self.actor, features)
        if self.gaussian:
            # the Gaussian in closed form: cheaper per step than building torch.distributions objects
            noise = th.randn_like(head)
            actions = head + self.std * noise
            log_probs = self.log_prob_constant - 0.5 * noise.square().sum(-1)
        else:
            distribution = th.distributions.Categorical(logits=head, validate_args=False)
            actions = distribution.sample()
            log_probs = distribution.log_prob(actions)
        return actions.reshape(-1, *actions.shape[2:]), values, log_probs


def forward_each(policies: Sequence[ActorCriticPolicy], observations: Sequence[PyTorchObs]) -> RolloutOutputs:
    """The same outputs as :class:`StackedPolicies`, one forward per context (for any architecture)."""
    outputs = [policy(obs) for policy, obs in zip(policies, observations, strict=True)]
    actions = th.cat([a for a, _, _ in outputs])
    values = th.stack([v.flatten() for _, v, _ in outputs])
    log_probs = th.stack([lp.flatten() for _, _, lp in outputs])
    return actions, values, log_probs


class StackedCritics:
    """
    The critics of all local policies fitted together: each context regresses its own value network on its own
    returns, in its own minibatches and with its own Adam state, exactly the arithmetic of one critic epoch
    loop per context (``PenalizedTRPO.fit_critic``), in one batched forward and backward per minibatch step.

    The weights and Adam states are read from the policies and their optimizers, and written back by
    :meth:`fit`. Use :meth:`build`, which returns None where that is not possible.

    :param policies: the local policies, one per context
    :param learning_rate: Adam's learning rate (None: the policies' optimizers' own)
    """

    def __init__(self, policies: Sequence[ActorCriticPolicy], learning_rate: float | None = None) -> None:
        self.policies = list(policies)
        self.template = policies[0]
        networks = [[*p.mlp_extractor.value_net, p.value_net] for p in policies]
        self.layers = [StackedLayer(layer, trainable=True) for layer in zip(*networks)]
        self.linears = [layer for layer in self.layers if layer.module is None]
        settings = {k: v for k, v in policies[0].optimizer.param_groups[0].items() if k != "params"}
        if learning_rate is not None:
            settings["lr"] = learning_rate
        self.optimizer = th.optim.Adam(self._parameters(), **settings)
        self._load_optimizer_state()

    @classmethod
    def build(cls, policies: Sequence[ActorCriticPolicy], learning_rate: float | None = None) -> StackedCritics | None:
        """
        The stacked critics, or None: for policies that are not plain MLP actor-critics, optimizers other than
        Adam (or with differing settings, or AMSGrad), or Adam states at different step counts.

        :param policies: the local policies, one per context
        :param learning_rate: Adam's learning rate (None: the policies' optimizers' own)
        """
        if not stackable(policies):
            return None
        optimizers = [policy.optimizer for policy in policies]
        settings = [{k: v for k, v in o.param_groups[0].items() if k != "params"} for o in optimizers]
        if any(type(o) is not th.optim.Adam or len(o.param_groups) != 1 for o in optimizers) or settings[0]["amsgrad"]:
            return None
        if any(setting != settings[0] for setting in settings):
            return None
        steps = {float(o.state[p]["step"]) if p in o.state else 0.0 for o, pol in zip(optimizers, policies)
                 for p in _critic_parameters(pol)}
        return cls(policies, learning_rate) if len(steps) == 1 else None

    def _parameters(self) -> Iterator[th.Tensor]:
        for layer in self.linears:
            yield layer.weight
            yield layer.bias

    def _pairs(self) -> Iterator[tuple[th.Tensor, list[th.Tensor], bool]]:
        """(stacked parameter, the parameter of each context, whether it is a transposed weight)."""
        for layer in self.linears:
            yield layer.weight, [m.weight for m in layer.modules], True
            yield layer.bias, [m.bias for m in layer.modules], False

    def _load_optimizer_state(self) -> None:
        for stacked, params, transposed in self._pairs():
            states = [policy.optimizer.state.get(param) for policy, param in zip(self.policies, params)]
            if any(not state for state in states):
                continue  # no step taken yet: Adam starts fresh, as each optimizer would
            self.optimizer.state[stacked] = {"step": states[0]["step"].clone()} | {
                key: th.stack([_stacked_view(state[key], transposed) for state in states]).reshape(stacked.shape)
                for key in ("exp_avg", "exp_avg_sq")
            }

    def _write_back(self) -> None:
        with th.no_grad():
            for stacked, params, transposed in self._pairs():
                state = self.optimizer.state.get(stacked)
                for i, (policy, param) in enumerate(zip(self.policies, params)):
                    param.copy_(_context_view(stacked[i], param, transposed))
                    if state:
                        policy.optimizer.state[param] = {"step": state["step"].clone()} | {
                            key: _context_view(state[key][i], param, transposed).contiguous()
                            for key in ("exp_avg", "exp_avg_sq")
                        }

    def _values(self, observations: list[PyTorchObs]) -> th.Tensor:
        x = th.stack([_features(self.template, obs) for obs in observations])  # (n_contexts, batch, features)
        for layer in self.layers:
            x = layer(x)
        return x.squeeze(-1)

    def fit(self, buffers: Sequence[RolloutBuffer], n_epochs: int, batch_size: int) -> list[float]:
        """
        ``n_epochs`` passes over every context's buffer in minibatches, all contexts in one step each.

        A step whose loss is not finite in some context is skipped for every context, with a warning, so that
        nothing non-finite reaches the weights.

        :param buffers: each context's rollout buffer (of one size), in the order of the policies
        :param n_epochs: the critic epochs
        :param batch_size: the minibatch size
        :return: each context's mean minibatch loss (NaN where no step was taken)
        """
        losses = []
        for _ in range(n_epochs):
            for batches in zip(*(buffer.get(batch_size) for buffer in buffers), strict=True):
                returns = th.stack([batch.returns for batch in batches])
                context_losses = (self._values([batch.observations for batch in batches]) - returns).square().mean(1)
                if not th.isfinite(context_losses).all():
                    warnings.warn("Non-finite value loss in the critic update: step skipped, parameters unchanged",
                                  RuntimeWarning, stacklevel=2)
                    continue
                self.optimizer.zero_grad()
                context_losses.sum().backward()  # each context's parameters get its own loss's gradient
                self.optimizer.step()
                losses.append(context_losses.detach())
        self._write_back()
        if not losses:
            return [float("nan")] * len(self.policies)
        return th.stack(losses).mean(0).tolist()


def _stacked_view(tensor: th.Tensor, transposed: bool) -> th.Tensor:
    """A context's weight (out, in) as the stacked layer holds it, (in, out); a bias as it is."""
    return tensor.T if transposed else tensor


def _context_view(row: th.Tensor, param: th.Tensor, transposed: bool) -> th.Tensor:
    """A context's row of a stacked tensor in the shape of its own parameter."""
    return row.T if transposed else row.reshape(param.shape)


def _critic_parameters(policy: ActorCriticPolicy) -> list[th.Tensor]:
    return [param for module in (*policy.mlp_extractor.value_net, policy.value_net) for param in module.parameters()]


class StackedCriticFit:
    """
    The critic regressions that learners with a separate one (TRPO's) leave to DnC: every context's critic in
    one stacked network (:class:`StackedCritics`) where their Adam states allow, fitted on a second thread while
    the local policies update where a second CPU is free. A critic plays no part in the penalties or the actor
    steps, so the weights are those of each learner's own :meth:`~LocalLearner.fit_critic` after its update.

    Learners whose critic is fitted in their update (PPO, A2C), or policies that cannot be stacked, keep doing
    so: then :meth:`beside` does nothing.

    :param learners: the local learners, one per context
    :param concurrent: fit beside the policy updates (None: when this process may use more than one CPU,
        ``usable_cpus()``); the weights are the same either way
    """

    def __init__(self, learners: Sequence[LocalLearner], concurrent: bool | None = None) -> None:
        self.learners = list(learners)
        self.concurrent = concurrent
        self.deferred = all(learner.separate_critic for learner in learners) and stackable(
            [learner.policy for learner in learners])
        for learner in self.learners:
            learner.fit_critic_in_train = not self.deferred

    @property
    def runs_concurrently(self) -> bool:
        """Whether the fit runs on a second thread."""
        return self.concurrent if self.concurrent is not None else usable_cpus() > 1

    @contextmanager
    def beside(self, progress_remaining: float) -> Iterator[None]:
        """
        Fit the critics during (or, on one thread, after) the policy updates run in this context, and log each
        context's value loss.

        :param progress_remaining: the training progress (1 to 0) for the learners' learning-rate schedule
        """
        if not self.deferred:
            yield
            return
        learning_rate = self.learners[0].lr_schedule(progress_remaining)
        # read before the updates: the weights and Adam states the critics start this iteration's fit from
        critics = StackedCritics.build([learner.policy for learner in self.learners], learning_rate=learning_rate)
        with ThreadPoolExecutor(max_workers=1) as pool:
            future = pool.submit(self.fit, critics) if critics is not None and self.runs_concurrently else None
            yield
            losses = future.result() if future is not None else self.fit(critics)
        for learner, loss in zip(self.learners, losses):
            learner.logger.record("train/value_loss", loss)

    def fit(self, critics: StackedCritics | None) -> list[float]:
        """
        Fit the critics now; without stacked critics (Adam states at different step counts) each learner fits its
        own, after the policy updates, since its optimizer also holds its actor.

        :param critics: the stacked critics built before the policy updates, or None
        :return: each learner's mean minibatch value loss
        """
        if critics is None:
            return [learner.fit_critic() for learner in self.learners]
        first = self.learners[0]
        return critics.fit([learner.rollout_buffer for learner in self.learners], n_epochs=first.critic_epochs,
                           batch_size=first.critic_batch_size)
