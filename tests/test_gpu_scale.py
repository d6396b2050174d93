"""``benchmarks/gpu_scale.py`` on Warp's CPU device with tiny sizes: it runs, and its figures add up."""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

pytestmark = pytest.mark.warp

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "gpu_scale.py"
TASK = "AntPosition-v0"
B = 16  # samples per context per iteration, in place of Appendix A's 50,000
ARGS = ["--device", "cpu", "--tasks", TASK, "--worlds", "4", "8", "--dnc-worlds", "8", "--batch-per-context", str(B),
        "--partition-samples", "64", "--iterations", "1", "--warmup-iterations", "0", "--env-steps", "3"]


def load_script():
    spec = importlib.util.spec_from_file_location("gpu_scale", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_tiny_cpu_run_prints_figures_that_add_up(tmp_path, capsys):
    pytest.importorskip("mujoco_warp", reason='MuJoCo Warp is not installed: pip install "sb3-dnc[gpu]"')
    path = tmp_path / "figures.json"
    load_script().main([*ARGS, "--json", str(path)])
    printed = capsys.readouterr().out
    figures = json.loads(path.read_text())
    assert printed.startswith("device: CPU (") and figures["device"].startswith("CPU (")
    (task,) = figures["tasks"]
    dnc = task["dnc"]
    assert set(task["env_steps_per_s"]) == {"4", "8"} and all(rate > 0 for rate in task["env_steps_per_s"].values())
    # the batch: 4 contexts x B over 8 slots
    assert dnc["samples_per_iteration"] == 4 * B == dnc["steps_per_slot"] * 8
    assert dnc["samples_per_s"] == pytest.approx(dnc["samples"] / dnc["wall_s"])
    assert dnc["share_of_env"] == pytest.approx(dnc["samples_per_s"] / task["env_steps_per_s"]["8"])
    # every part timed exclusively: none negative, and together the iteration's wall time
    assert all(seconds >= 0 for seconds in dnc["part_seconds"].values())
    assert sum(dnc["part_seconds"].values()) == pytest.approx(dnc["wall_s"], rel=0.02)
    assert sum(dnc["shares_percent"].values()) == pytest.approx(100, abs=2)
    for part in ("physics", "policy forwards", "local updates", "critic fit", "resets"):
        assert dnc["part_seconds"][part] > 0, part  # each was reached and timed
    # Appendix A's AntPosition budget: 4 contexts x 50,000 samples x 750 iterations
    assert task["paper_samples"] == 150_000_000
    assert task["projected_hours"] * 3600 == pytest.approx(150_000_000 / dnc["samples_per_s"])
    assert f"{TASK}\n" in printed and "paper-budget trial 150,000,000 samples" in printed
    assert "not judged on the CPU device" in printed and "met)" not in printed  # the requirements are a GPU's
    shares = printed.split("iteration parts", 1)[1].split("\n", 1)[0]
    assert sum(float(share.rsplit(" ", 1)[1].rstrip("%")) for share in shares.split(",")) == pytest.approx(100, abs=2)
