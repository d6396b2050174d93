"""All local policies in one batched forward, for collecting the rollouts of every context in one pass."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch as th
from stable_baselines3.common.distributions import CategoricalDistribution, DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs
from torch import nn

# (actions of all slots in slot order, values (n_contexts, n), log-probabilities (n_contexts, n))
RolloutOutputs = tuple[th.Tensor, th.Tensor, th.Tensor]


def _has_parameters(module: nn.Module) -> bool:
    return any(True for _ in module.parameters())


class StackedLayer:
    """One layer of every local network: stacked Linear weights applied with one ``baddbmm``, or a parameter-free module."""

    def __init__(self, modules: Sequence[nn.Module]) -> None:
        first = modules[0]
        self.module = None if isinstance(first, nn.Linear) else first
        if self.module is None:
            self.weight = th.stack([m.weight.detach().T for m in modules])  # (n_contexts, in, out)
            self.bias = th.stack([m.bias.detach() for m in modules]).unsqueeze(1)  # (n_contexts, 1, out)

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
            log_std = th.stack([p.log_std.detach() for p in policies]).unsqueeze(1)  # (n_contexts, 1, act)
            self.std = log_std.exp()
            # log N(mean + std * z; mean, std) summed over dimensions = -|z|^2 / 2 + this constant
            self.log_prob_constant = -(log_std.sum(-1) + 0.5 * log_std.shape[-1] * math.log(2 * math.pi))

    @classmethod
    def build(cls, policies: Sequence[ActorCriticPolicy]) -> StackedPolicies | None:
        """The stacked policies, or None if their architecture is not a plain MLP actor-critic."""
        policy = policies[0]
        layers = [*policy.mlp_extractor.policy_net, *policy.mlp_extractor.value_net]
        supported = (
            not _has_parameters(policy.features_extractor)
            and not _has_parameters(policy.pi_features_extractor)
            and all(isinstance(layer, nn.Linear) or not _has_parameters(layer) for layer in layers)
            and isinstance(policy.action_dist, DiagGaussianDistribution | CategoricalDistribution)
            and not policy.squash_output
        )
        return cls(policies) if supported else None

    def _run(self, layers: list[StackedLayer], x: th.Tensor) -> th.Tensor:
        for layer in layers:
            x = layer(x)
        return x

    def __call__(self, observations: PyTorchObs) -> RolloutOutputs:
        """
        :param observations: observations of all slots, slot-ordered in consecutive blocks per context
        :return: sampled actions, values and log-probabilities
        """
        features = self.template.extract_features(observations)
        if isinstance(features, tuple):  # separate (parameter-free) extractors give the same features
            features = features[0]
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
