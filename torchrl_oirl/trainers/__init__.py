"""The replay-free on-policy trainer, its checkpoints, loggers and evaluation."""
from torchrl_oirl.trainers.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from torchrl_oirl.trainers.evaluation import evaluate_policy
from torchrl_oirl.trainers.logging import make_logger
from torchrl_oirl.trainers.oirl_hook import DiscriminatorHook
from torchrl_oirl.trainers.option_diversity import OptionDiversityHook
from torchrl_oirl.trainers.on_policy import (
    BatchHook,
    NonFiniteBatchError,
    OnPolicyConfig,
    OnPolicyTrainer,
    check_finite_batch,
    seed_everything,
)

__all__ = [
    "OnPolicyTrainer",
    "OnPolicyConfig",
    "BatchHook",
    "DiscriminatorHook",
    "OptionDiversityHook",
    "seed_everything",
    "evaluate_policy",
    "make_logger",
    "save_checkpoint",
    "load_checkpoint",
    "CheckpointError",
    "NonFiniteBatchError",
    "check_finite_batch",
]
