"""``benchmarks/goal_reach.py``'s figures of followed episodes, worked by hand."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def goal_reach(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))  # the script imports its neighbours as the command line does
    return importlib.import_module("goal_reach")


def test_the_figures_of_three_episodes(goal_reach):
    episodes = [
        # arrives at step 2, leaves at the end: not a success, 2 of its 3 steps from the arrival within 0.5 m
        {"distances": np.array([3.0, 1.0, 0.4, 0.3, 0.6]), "goal": np.array([1.0, 0.0])},
        # arrives at step 1 and stays; ends early (3 steps of 5): a success
        {"distances": np.array([2.0, 0.2, 0.1]), "goal": np.array([0.0, 1.0])},
        # never comes within 0.5 m
        {"distances": np.array([4.0, 3.0, 2.0, 1.5, 1.0]), "goal": np.array([-1.0, -0.1])},
    ]
    figures = goal_reach.summarize(episodes, radius=0.5, horizon=5)
    assert figures["episodes"] == 3 and figures["ended_early"] == 1
    assert figures["success"] == pytest.approx(1 / 3) and figures["ever_within"] == pytest.approx(2 / 3)
    assert figures["share_of_steps_within_after_arrival"] == pytest.approx((2 / 3 + 1) / 2)
    assert figures["median_arrival_step"] == 1.5
    assert figures["final_quartiles"] == pytest.approx([0.35, 0.6, 0.8])  # of 0.6, 0.1, 1.0
    assert figures["closest_quartiles"] == pytest.approx([0.2, 0.3, 0.65])  # of 0.3, 0.1, 1.0
    # goals at 0, 90 and 185 degrees round the start: quadrants 0, 1 and 2; none in quadrant 3
    success = figures["success_by_quadrant"]
    assert success[:3] == [0.0, 1.0, 0.0] and np.isnan(success[3])


def test_no_arrival_gives_no_arrival_figures(goal_reach):
    figures = goal_reach.summarize([{"distances": np.array([2.0, 1.0]), "goal": np.array([0.0, -1.0])}], 0.5, 2)
    assert figures["ever_within"] == 0.0 and figures["ended_early"] == 0
    assert np.isnan(figures["share_of_steps_within_after_arrival"]) and np.isnan(figures["median_arrival_step"])
    assert figures["success_by_quadrant"][3] == 0.0  # 270 degrees
