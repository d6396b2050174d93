"""The options that make DnC run as the authors' code: the central policy's own RL step, the reset at the
first iteration and the authors' penalty form (each against values worked out independently)."""

import copy

import numpy as np
import pytest
import torch as th

from sb3_dnc import DnC
from sb3_dnc.dnc.policies import actor_parameters
from tests.test_dnc import FAST, full_gaussian_kl, merged, point_env

ITERATION = 4 * FAST["n_steps"]  # 4 slots, one per context


class CentralUpdates:
    """Wraps the central learner's ``train``: the central policy before and after each of its updates."""

    def __init__(self, model: DnC) -> None:
        self.model, self.pairs = model, []
        learner = model.central_step.learner
        train = learner.train

        def spy(*args, **kwargs):
            before = copy.deepcopy(model.policy)
            train(*args, **kwargs)
            states = th.as_tensor(learner.rollout_buffer.observations.reshape(-1, 4))
            self.pairs.append((before, copy.deepcopy(model.policy), states))

        learner.train = spy


def test_central_rl_steps_the_central_policy_every_iteration_within_the_step_size():
    model = DnC("MlpPolicy", point_env(), central_rl=True, distillation_period=1000, seed=0,
                **merged(FAST, n_steps=64, local_kwargs=dict(target_kl=0.01)))
    updates = CentralUpdates(model)
    model.learn(3 * model.samples_per_iteration)
    assert len(updates.pairs) == model._n_updates == 3
    for before, after, states in updates.pairs:
        kl = full_gaussian_kl(after, before, states)  # D_KL(pi_c,new || pi_c,old) on its own states
        assert 0.0005 < kl <= 0.01, kl
    # per iteration: 4 contexts x 64 steps, then the central policy's whole 20-step episodes on 4 slots: 64 // 4 steps
    # each and up to 19 more to the end of the episode under way
    assert model.num_timesteps == 3 * (4 * 64 + 4 * (16 + 19))


def episode_start_states(buffer) -> np.ndarray:
    """The states that began an episode in a rollout buffer the learner's update has flattened (slot-major)."""
    starts = buffer.episode_starts.swapaxes(0, 1).reshape(-1).astype(bool)
    return buffer.observations.reshape(len(starts), -1)[starts]


def test_central_rollouts_cover_the_whole_task_and_the_locals_restart_in_their_contexts():
    model = DnC("MlpPolicy", point_env(), central_rl=dict(n_steps=40), distillation_period=1000, seed=0, **FAST)
    model.learn(2 * ITERATION)
    assert model.central_step.learner.n_steps == 40
    starts = episode_start_states(model.central_step.learner.rollout_buffer)  # every slot's first state, later resets
    assert len(starts) >= 8 and len(np.unique(model.partition(starts))) > 1  # goals of several contexts
    for context, learner in enumerate(model.learners):
        local_starts = episode_start_states(learner.rollout_buffer)
        assert len(local_starts) and (model.partition(local_starts) == context).all()


def test_central_rl_with_ppo_learners_trains_the_central_policy_and_saves():
    model = DnC("MlpPolicy", point_env(), local_learner="ppo", central_rl=True, distillation_period=1000,
                local_kwargs=dict(n_epochs=2, batch_size=32), seed=0, n_steps=32, n_partition_samples=400,
                distillation_kwargs=dict(n_epochs=2, batch_size=64))
    central = [p.detach().clone() for p in actor_parameters(model.policy)]
    model.learn(ITERATION)
    assert any(not th.equal(a, b) for a, b in zip(central, actor_parameters(model.policy)))


def test_central_rl_model_saves_and_loads_its_central_optimizer(tmp_path):
    model = DnC("MlpPolicy", point_env(), central_rl=True, distillation_period=1000, seed=0, **FAST)
    model.learn(ITERATION)
    model.save(tmp_path / "model.zip")
    loaded = DnC.load(tmp_path / "model.zip", env=point_env())
    assert loaded.central_rl and loaded.central_step.policy is loaded.policy
    assert loaded.central_step.learner.policy is loaded.policy
    for a, b in zip(model.policy.parameters(), loaded.policy.parameters()):
        assert th.equal(a, b)
    saved_state = model.policy.optimizer.state_dict()["state"]
    loaded_state = loaded.policy.optimizer.state_dict()["state"]
    assert saved_state.keys() == loaded_state.keys() and saved_state
    for key in saved_state:
        assert th.equal(saved_state[key]["exp_avg"], loaded_state[key]["exp_avg"])


@pytest.mark.parametrize("schedule, resets", [("paper", {3, 6}), ("authors", {1, 4})])
def test_first_distillation_places_the_resets(schedule, resets):
    model = DnC("MlpPolicy", point_env(), distillation_period=3, seed=0,
                **merged(FAST, distillation_kwargs=dict(first_distillation=schedule)))
    seen = set()
    for done in range(1, 7):
        model.learn(ITERATION, reset_num_timesteps=False)
        locals_are_central = all(
            th.equal(a, b) for local in model.local_policies
            for a, b in zip(actor_parameters(local), actor_parameters(model.policy))
        )
        if locals_are_central:
            seen.add(done)
    assert seen == resets
    assert model.n_distillations == 2


@pytest.mark.parametrize("kwargs, message", [
    (dict(penalty_form="author"), r"Unknown penalty_form 'author'; expected one of \['authors', 'paper'\]"),
    (dict(penalty_form="authors", variant="centralized"), r"penalty_form='authors' is a form of the pairwise penalty"),
    (dict(penalty_form="authors", variant="unconstrained"), r"has no penalty"),
    (dict(distillation_kwargs=dict(first_distillation="first")),
     r"Unknown first_distillation 'first'; expected one of \['authors', 'paper'\]"),
    (dict(central_rl=dict(n_steps=0)), r"central_rl n_steps must be >= 1"),
])
def test_bad_authors_options_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DnC("MlpPolicy", point_env(), **kwargs)


@pytest.mark.parametrize("form, expected", [("paper", "PairwiseKLPenalty"), ("authors", "KLOnOthersPenalty")])
def test_penalty_form_chooses_the_penalty_the_local_learners_get(form, expected):
    model = DnC("MlpPolicy", point_env(), penalty_form=form, distillation_period=1000, seed=0, **FAST)
    given = []
    for learner in model.learners:
        train = learner.train
        learner.train = lambda *args, _train=train, **kwargs: (given.append(type(kwargs["penalty"]).__name__),
                                                               _train(*args, **kwargs))
    model.learn(ITERATION)
    assert given == [expected] * 4
