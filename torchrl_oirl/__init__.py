"""torchrl-oirl: adversarial inverse RL over options (oIRL) as TorchRL components."""
__version__ = "0.1.0"
