"""The examples run end to end with a tiny budget."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_example(name: str, *args: str, cwd: Path) -> str:
    """Run examples/<name> as the README does and return its output (fails the test on a non-zero exit)."""
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    result = subprocess.run([sys.executable, str(ROOT / "examples" / name), *args], cwd=cwd, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result.stdout


def test_quickstart(tmp_path: Path) -> None:
    out = run_example("quickstart.py", "--timesteps", "1024", "--n-steps", "128", "--partition-samples", "100",
                      "--eval-episodes", "1", "--save-path", str(tmp_path / "model"), cwd=tmp_path)
    assert (tmp_path / "model.zip").is_file()
    assert re.search(r"Central policy on AntPosition-v0: mean return -?\d+\.\d+ \+/- \d+\.\d+ over 1 episodes", out)


def test_custom_env(tmp_path: Path) -> None:
    out = run_example("custom_env.py", "--timesteps", "1024", "--n-steps", "64", "--eval-episodes", "1", cwd=tmp_path)
    for name in ("k-means on context_features=[2, 3]", "GridPartition over the goal", "partition=goal_quadrant"):
        assert re.search(re.escape(name) + r".*rho = \[.*\]\s+central policy return\s+-?\d+\.\d+", out), out


def test_compare_with_trpo(tmp_path: Path) -> None:
    plot = tmp_path / "curves.png"
    out = run_example("compare_with_trpo.py", "--env", "Pendulum-v1", "--timesteps", "1024", "--n-steps", "64",
                      "--eval-every", "512", "--eval-episodes", "1", "--partition-samples", "100", "--plot", str(plot),
                      cwd=tmp_path)
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.startswith(("DnC ", "TRPO "))}
    assert set(rows) == {"DnC", "TRPO"}
    assert rows["DnC"][1] == rows["TRPO"][1] == "256"  # equal samples per iteration: 4 contexts x 64 = 256
    assert rows["DnC"][2] == rows["TRPO"][2] == "1024"
    assert plot.is_file() and plot.stat().st_size > 5000
