"""The experiment grid of Ghosh et al. (ICLR 2018) on Ray Tune, with its budgets and reports.

``python -m sb3_dnc.benchmark --help`` runs a grid; ``python -m sb3_dnc.benchmark report DIR`` reports it.
"""

from sb3_dnc.benchmark.budgets import BUDGETS, Budget, get_budget
from sb3_dnc.benchmark.grid import GridSpec, cells, run_grid
from sb3_dnc.benchmark.report import write_report

__all__ = ["BUDGETS", "Budget", "GridSpec", "cells", "get_budget", "run_grid", "write_report"]
