from sb3_dnc.dnc.contexts import ContextPartition, FunctionPartition, GridPartition, KMeansPartition
from sb3_dnc.dnc.dnc import DnC
from sb3_dnc.dnc.ensemble import LocalEnsemble
from sb3_dnc.dnc.learners import LOCAL_ALGORITHMS
from sb3_dnc.dnc.penalized_a2c import PenalizedA2C
from sb3_dnc.dnc.penalized_ppo import PenalizedPPO
from sb3_dnc.dnc.penalized_trpo import PenalizedTRPO
from sb3_dnc.dnc.variants import VARIANTS

__all__ = [
    "LOCAL_ALGORITHMS",
    "VARIANTS",
    "ContextPartition",
    "DnC",
    "FunctionPartition",
    "GridPartition",
    "KMeansPartition",
    "LocalEnsemble",
    "PenalizedA2C",
    "PenalizedPPO",
    "PenalizedTRPO",
]
