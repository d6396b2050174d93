"""The algorithm: DnC, its local learners, contexts, penalties and distillation. It imports no task package,
simulator, zoo or tuner: the plugin layer (:mod:`sb3_dnc`) installs what the project's tasks add."""

from sb3_dnc.dnc.contexts import ContextPartition, FunctionPartition, GridPartition, KMeansPartition
from sb3_dnc.dnc.dnc import DnC
from sb3_dnc.dnc.ensemble import LocalEnsemble
from sb3_dnc.dnc.hooks import register_default_budget
from sb3_dnc.dnc.local_learner import LOCAL_LEARNERS, LocalLearner, register_local_learner
from sb3_dnc.dnc.penalized_a2c import PenalizedA2C  # each built-in learner registers itself as it is imported
from sb3_dnc.dnc.penalized_ppo import PenalizedPPO
from sb3_dnc.dnc.penalized_trpo import PenalizedTRPO
from sb3_dnc.dnc.variants import VARIANTS
from sb3_dnc.dnc.vec_env_factory import register_vec_env_factory

__all__ = [
    "LOCAL_LEARNERS",
    "VARIANTS",
    "ContextPartition",
    "DnC",
    "FunctionPartition",
    "GridPartition",
    "KMeansPartition",
    "LocalEnsemble",
    "LocalLearner",
    "PenalizedA2C",
    "PenalizedPPO",
    "PenalizedTRPO",
    "register_default_budget",
    "register_local_learner",
    "register_vec_env_factory",
]
