import os

import pytest
import torch

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")
# W&B must not redirect the test process's stdout/stderr (it would swallow pytest's report)
os.environ.setdefault("WANDB_CONSOLE", "off")
torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
    yield
