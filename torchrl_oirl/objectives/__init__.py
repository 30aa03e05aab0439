"""Losses: PPOC for the policy over options, the recursive per-option AIRL discriminator, oIRL."""
from torchrl_oirl.objectives.discriminator_loss import EnvLookahead, RecursiveDiscriminatorLoss
from torchrl_oirl.objectives.oirl import OIRLLoss
from torchrl_oirl.objectives.ppoc import PPOCLoss
from torchrl_oirl.objectives.value import OptionAwareGAE

__all__ = ["PPOCLoss", "OptionAwareGAE", "RecursiveDiscriminatorLoss", "EnvLookahead", "OIRLLoss"]
