"""Device placement of DnC's computations, checked on a machine with one device (the CPU).

On a GPU, a tensor made without ``device=`` lands on the CPU, and the first op that combines it with a model
tensor fails (or, for an index, copies it to the GPU at every use). With only a CPU nothing fails, so
:class:`DeviceAudit` keeps a second, virtual placement on every tensor and applies PyTorch's device rules to it:

* a tensor is *host-made* when a call with no tensor input made it without an explicit ``device`` (``th.tensor``,
  ``th.as_tensor``, ``th.zeros``, ``th.arange``, ``th.randperm``, ..., and ``th.from_numpy``), or when ``.cpu()``
  made it; ``.to(device)`` and any call given ``device=`` make a *placed* one. Every other result is placed if
  any of its tensor inputs is (parameters, buffers and everything SB3 made with its ``device`` count as placed),
  and host-made if all of them are;
* an op that takes a host-made tensor with at least one dimension together with a placed one is recorded: on
  CUDA it would raise, or copy to the GPU (indexing); 0-d host tensors may meet placed ones (PyTorch allows
  CPU scalars beside CUDA tensors, e.g. Adam's step counts). ``.to``, ``.cpu``, ``.cuda`` and ``copy_`` move
  data between devices and are not recorded;
* ``.numpy()`` (or ``np.asarray``) of a placed tensor is recorded: on CUDA it needs ``.cpu()`` first.

Where ``.cpu()`` or ``.to()`` return the tensor itself (the CPU case), the audit returns an alias instead, so that
the original keeps its own placement as it would on a GPU. A forgotten ``.to(device)`` therefore leaves a
host-made tensor that is recorded where it meets the model, as on CUDA. What it cannot tell apart is an explicit
``device="cpu"`` from the model's device, which are the same here.

The mode runs on the calling thread only, so the models here fit their critics on it
(``model.critic_fit.concurrent = False``).
"""

from __future__ import annotations

import traceback

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from torch.overrides import TorchFunctionMode
from torch.utils._pytree import tree_flatten

from sb3_dnc import DnC
from sb3_dnc.dnc.diagnostics import policy_divergences
from tests.point_env import PointGoalEnv
from tests.test_dnc import merged

HOST_MADE = "_audit_host_made"
MOVES = {th.Tensor.to, th.Tensor.cpu, th.Tensor.cuda, th.as_tensor}  # may return their input itself
TRANSFERS = {th.Tensor.to, th.Tensor.cpu, th.Tensor.cuda, th.Tensor.copy_}
HOST_READS = {th.Tensor.numpy, th.Tensor.__array__}


def _host_made(tensor: th.Tensor) -> bool:
    return getattr(tensor, HOST_MADE, False)


def _name(func) -> str:
    """The op's name and the innermost line of the project (or of SB3) that called it."""
    name = getattr(func, "__qualname__", None) or getattr(func, "__name__", repr(func))
    callers = [frame for frame in traceback.extract_stack() if "sb3_dnc" in frame.filename
               or "stable_baselines3" in frame.filename or "sb3_contrib" in frame.filename]
    return f"{name} at {callers[-1].filename}:{callers[-1].lineno}" if callers else name


class DeviceAudit(TorchFunctionMode):
    """
    Records the ops that would mix devices (or read a device tensor into numpy) if the model were on a GPU.

    :ivar violations: one line per recorded op: its name and the line of the project or of SB3 that called it
    """

    def __init__(self) -> None:
        super().__init__()
        self.violations: list[str] = []

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        inputs = [leaf for leaf in tree_flatten((args, kwargs))[0] if isinstance(leaf, th.Tensor)]
        self._check(func, inputs)
        result = func(*args, **kwargs)
        return self._place(func, args, kwargs, inputs, result)

    def _check(self, func, inputs: list[th.Tensor]) -> None:
        placed = [t for t in inputs if not _host_made(t)]
        if func in HOST_READS and placed:
            self.violations.append(f"{_name(func)} of a device tensor (needs .cpu())")
        elif func not in TRANSFERS and placed and any(_host_made(t) and t.dim() > 0 for t in inputs):
            self.violations.append(f"{_name(func)} mixes a host-made tensor with a device one")

    def _place(self, func, args, kwargs, inputs: list[th.Tensor], result):
        if kwargs.get("device") is not None or func is th.Tensor.cuda or func is th.Tensor.to and _moves(args, kwargs):
            host = False
        elif func is th.Tensor.cpu or not inputs:
            host = True
        else:
            host = all(_host_made(t) for t in inputs)
        if isinstance(result, th.Tensor):
            if result is (args[0] if args else None):
                if func not in MOVES:
                    return result  # in place: the tensor keeps its placement
                if _host_made(result) != host:
                    result = result.view_as(result)  # on a GPU a transfer makes a new tensor; the original stays put
            setattr(result, HOST_MADE, host)
            return result
        for leaf in tree_flatten(result)[0]:
            if isinstance(leaf, th.Tensor) and not any(leaf is t for t in inputs):
                setattr(leaf, HOST_MADE, host)
        return result


def _moves(args, kwargs) -> bool:
    """Whether a ``.to`` call names a device (or a tensor to take it from), not only a dtype."""
    if "device" in kwargs or "other" in kwargs:
        return True
    return any(isinstance(arg, str | th.device | th.Tensor) for arg in args[1:])


@pytest.fixture
def audit(monkeypatch):
    """A :class:`DeviceAudit`; ``th.from_numpy`` (which function modes do not see) makes host-made tensors in it."""
    mode = DeviceAudit()
    original = th.from_numpy

    def from_numpy(array):
        tensor = original(array)
        setattr(tensor, HOST_MADE, True)
        return tensor

    monkeypatch.setattr(th, "from_numpy", from_numpy)
    return mode


def test_the_audit_records_what_would_fail_on_a_gpu(audit):
    weight = th.nn.Parameter(th.ones(3))
    with audit:
        _ = (weight * th.ones(3, device=weight.device)).sum()  # placed
        _ = weight * th.tensor(2.0)  # a CPU scalar may meet a GPU tensor
        _ = weight[th.arange(2, device=weight.device)]
        _ = (weight * 2).detach().cpu().numpy()
        _ = weight * th.as_tensor(np.ones(3), dtype=th.float32).to(weight.device)
        assert audit.violations == []
        _ = weight * th.as_tensor(np.ones(3), dtype=th.float32)  # no device
        _ = weight[th.randperm(3)]  # host indices
        host = th.zeros(3)
        _ = host.to(weight.device)
        _ = weight + host  # the original stays on the host after a .to()
        _ = (weight * 2).detach().numpy()  # no .cpu()
        _ = weight * th.from_numpy(np.ones(3, dtype=np.float32))
    assert len(audit.violations) == 5, audit.violations


CASES = {
    "trpo_pairwise_central_rl": dict(distillation_period=1, central_rl=True,
                                     local_kwargs=dict(n_critic_updates=1, batch_size=32)),
    "ppo_pairwise_subsampled_nll": dict(local_learner="ppo", distillation_kwargs=dict(loss="nll"),
                                        local_kwargs=dict(penalty_fraction=0.5, n_epochs=1, batch_size=32)),
    "ppo_authors_form_mean_loss": dict(local_learner="ppo", penalty_form="authors",
                                       distillation_kwargs=dict(loss="mean", between_distillations="authors"),
                                       local_kwargs=dict(penalty_fraction=0.5, n_epochs=1, batch_size=32)),
    "a2c_centralized": dict(local_learner="a2c", variant="centralized", distillation_period=1),
    "trpo_distral_discrete": dict(variant="distral", distillation_period=1, local_kwargs=dict(n_critic_updates=1),
                                  env_kwargs=dict(discrete=True)),
}


@pytest.mark.filterwarnings("ignore:learn\\(:UserWarning")  # two iterations: fewer distillations than DnC advises
@pytest.mark.parametrize("case", sorted(CASES))
def test_dnc_iterations_keep_every_tensor_on_the_models_device(case, audit):
    """Rollouts, penalties, local updates, critic fits, distillations, predictions and diagnostics under the audit."""
    settings = dict(CASES[case])
    env = make_vec_env(PointGoalEnv, n_envs=4, seed=0, env_kwargs=settings.pop("env_kwargs", {"horizon": 8}))
    model = DnC("MlpPolicy", env, n_steps=16, n_partition_samples=200, seed=0, device="cpu",
                policy_kwargs=dict(net_arch=[16]),
                **merged(dict(distillation_kwargs=dict(n_epochs=1, batch_size=32)), **settings))
    model.critic_fit.concurrent = False
    observations = env.reset()
    with audit:
        model.learn(2 * model.samples_per_iteration)
        model.distill()
        model.predict(observations, deterministic=True)
        actions, contexts = model.local_ensemble().predict(observations)
        divergences = policy_divergences(model.policy, list(model.local_policies), observations, contexts)
    assert model.n_distillations >= 1 and np.isfinite(divergences["ensemble_to_central_kl"])
    assert audit.violations == [], sorted(set(audit.violations))
