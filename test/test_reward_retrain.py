"""``benchmarks/reward_retrain.py``: PPO on a run's frozen learned reward, on its source (argument checks)."""
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
reward_retrain = pytest.importorskip("reward_retrain")


def test_its_own_budget_is_checked_before_any_work(tmp_path):
    key = "gait-AIRL-Ant-s0-f1024000"  # any oIRL/AIRL run of the plan (the run checks: paper_tables.learner_run)
    (tmp_path / key / "checkpoints").mkdir(parents=True)
    (tmp_path / key / "checkpoints" / "latest.pt").write_bytes(b"")
    with pytest.raises(SystemExit, match="--frames and --episodes must be positive"):
        reward_retrain.main(["--run", key, "--run-dir", str(tmp_path), "--frames", "0"])
