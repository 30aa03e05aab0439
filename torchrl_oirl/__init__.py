"""torchrl-oirl: adversarial inverse RL over options (oIRL) as TorchRL components.

The pieces a user composes are reachable from here (imported on first use, so ``import torchrl_oirl``
stays light and ``torchrl_oirl.keys`` imports nothing above it); each also lives in its subpackage
(``torchrl_oirl.envs``, ``.modules``, ``.objectives``, ``.trainers``, ``.data``).

Example:
    >>> import torchrl_oirl
    >>> from torchrl_oirl.trainers import DiscriminatorHook
    >>> torchrl_oirl.DiscriminatorHook is DiscriminatorHook
    True
"""
from importlib import import_module

__version__ = "0.1.0"

_EXPORTS = {
    "make_env": "torchrl_oirl.envs",
    "make_option_env": "torchrl_oirl.envs",
    "LearnedRewardTransform": "torchrl_oirl.envs",
    "OptionKeys": "torchrl_oirl.keys",
    "make_option_actor_critic": "torchrl_oirl.modules",
    "OptionActor": "torchrl_oirl.modules",
    "OptionAIRLDiscriminator": "torchrl_oirl.modules",
    "PPOCLoss": "torchrl_oirl.objectives",
    "RecursiveDiscriminatorLoss": "torchrl_oirl.objectives",
    "OIRLLoss": "torchrl_oirl.objectives",
    "OnPolicyTrainer": "torchrl_oirl.trainers",
    "OnPolicyConfig": "torchrl_oirl.trainers",
    "DiscriminatorHook": "torchrl_oirl.trainers",
    "collect_demonstrations": "torchrl_oirl.data",
    "load_demonstrations": "torchrl_oirl.data",
}
"""Public name → the subpackage that defines it."""

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value  # once imported, a plain attribute
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *_EXPORTS})
