"""``benchmarks/reward_retrain.py``: PPO on a run's frozen learned reward, on its source (argument checks)."""
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
reward_retrain = pytest.importorskip("reward_retrain")


def test_bad_arguments_are_refused_before_any_work(tmp_path):
    with pytest.raises(SystemExit, match="is not an oIRL/AIRL run of the plan"):
        reward_retrain.main(["--run", "hierarchical-expert-Ant-s0-f1200000", "--run-dir", str(tmp_path)])
    key = "hierarchical-AIRL-AntMaze-fixed_horizon-bound0.5-s0-f1024000"
    with pytest.raises(SystemExit, match="No checkpoint at .*checkpoints/latest.pt"):
        reward_retrain.main(["--run", key, "--run-dir", str(tmp_path)])
    (tmp_path / key / "checkpoints").mkdir(parents=True)
    (tmp_path / key / "checkpoints" / "latest.pt").write_bytes(b"")
    with pytest.raises(SystemExit, match="--frames and --episodes must be positive"):
        reward_retrain.main(["--run", key, "--run-dir", str(tmp_path), "--frames", "0"])
