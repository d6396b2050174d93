from sb3_dnc.dnc.contexts import ContextPartition, FunctionPartition, GridPartition, KMeansPartition
from sb3_dnc.dnc.dnc import DnC
from sb3_dnc.dnc.ensemble import LocalEnsemble
from sb3_dnc.dnc.penalized_trpo import PenalizedTRPO
from sb3_dnc.dnc.variants import VARIANTS

__all__ = [
    "VARIANTS",
    "ContextPartition",
    "DnC",
    "FunctionPartition",
    "GridPartition",
    "KMeansPartition",
    "LocalEnsemble",
    "PenalizedTRPO",
]
