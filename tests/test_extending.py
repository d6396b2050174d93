"""What docs/architecture.rst says a new learner takes is all it takes: one LocalLearner subclass and one
register_learner entry make it DnC's ``local_learner``, a method of every variant, an rl-zoo3 algorithm and a grid
method. (A new physics backend: tests/test_backends.py.)"""

import copy

import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc import DnC, methods
from sb3_dnc.dnc import local_learner
from sb3_dnc.dnc.penalized_gradient import PenalizedGradientLearner
from sb3_dnc.dnc.variants import VARIANTS
from tests.point_env import PointGoalEnv


class ToyA2C(PenalizedGradientLearner, A2C):
    """A2C as a DnC learner under another name: the whole of a gradient learner's module."""

    algorithm = A2C


@pytest.fixture
def toy_learner():
    tables = (methods.LEARNERS, methods.METHODS, methods.METHOD_PARTS, local_learner.LOCAL_LEARNERS)
    saved = [copy.copy(table) for table in tables]
    methods.register_learner(methods.LearnerEntry("toy", ToyA2C, A2C, label="Toy", method_suffix="_toy"))
    yield
    for table, before in zip(tables, saved):
        table.clear()
        table.update(before)


def test_a_registered_learner_is_dncs_local_learner_and_a_method_of_every_variant(toy_learner):
    env = make_vec_env(PointGoalEnv, n_envs=4, seed=0)
    model = DnC("MlpPolicy", env, local_learner="toy", n_steps=16, n_partition_samples=100, distillation_period=1,
                local_kwargs=dict(ent_coef=0.01), policy_kwargs=dict(net_arch=[8]), seed=0)
    assert all(type(learner) is ToyA2C and learner.ent_coef == 0.01 for learner in model.learners)
    before = [p.detach().clone() for p in model.local_policies[0].parameters()]
    model.learn(2 * 64)
    assert model.n_distillations == 2 and model.num_timesteps == 128
    assert any(not th.equal(a, b) for a, b in zip(before, model.local_policies[0].parameters()))
    # every variant with it is a method named variant + suffix, whose class declares the learner; the baseline too
    for variant in VARIANTS.values():
        cls = methods.METHODS[variant.method + "_toy"]
        assert cls.default_local_learner == "toy" and issubclass(cls, DnC)
        assert methods.method_label(variant.method + "_toy") == variant.label.format("-Toy")
    assert methods.METHODS["toy"] is A2C and methods.learner_of("dnc_toy").learner_class is ToyA2C
    # flat hyperparameters sort into DnC's own and the learner's
    assert methods.arrange_kwargs("dnc_toy", {"n_steps": 8, "ent_coef": 0.1}) == {"n_steps": 8,
                                                                                "local_kwargs": {"ent_coef": 0.1}}
    assert methods.arrange_kwargs("toy", {"n_steps": 8, "ent_coef": 0.1}) == {"n_steps": 8, "ent_coef": 0.1}


def test_a_registered_learner_is_an_rl_zoo3_algorithm(toy_learner):
    from rl_zoo3 import ALGOS

    from sb3_dnc.zoo import register

    register()
    try:
        assert ALGOS["dnc_toy"] is methods.METHODS["dnc_toy"] and ALGOS["toy"] is A2C
    finally:
        for name in [name for name in ALGOS if name == "toy" or name.endswith("_toy")]:
            del ALGOS[name]


def test_a_learner_name_taken_by_another_class_is_refused(toy_learner):
    class Other(ToyA2C):
        pass

    with pytest.raises(ValueError, match="registered already"):
        methods.register_learner(methods.LearnerEntry("toy", Other, A2C, label="Other", method_suffix="_other"))
    local_learner.LOCAL_LEARNERS["other"] = ToyA2C
    with pytest.raises(ValueError, match="'other' is ToyA2C in the core"):
        methods.register_learner(methods.LearnerEntry("other", Other, A2C, label="Other", method_suffix="_other"))


def test_an_unregistered_learner_class_works_without_methods():
    env = make_vec_env(PointGoalEnv, n_envs=2, seed=0)
    model = DnC("MlpPolicy", env, n_contexts=2, local_learner=ToyA2C, n_steps=8, n_partition_samples=50,
                policy_kwargs=dict(net_arch=[8]), seed=0)
    assert local_learner.local_learner_name(model.local_learner) is None and local_learner.local_learner_name("a2c") == "a2c"
    with pytest.raises(ValueError, match="has no methods"):
        model.learn()  # no shipped budget for a learner without methods
    assert np.isfinite(model.predict(env.reset())[0]).all()
