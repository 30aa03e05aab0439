"""Tensordict keys shared by the option modules and the losses.

One dataclass, so a key is renamed in one place (``OptionKeys(option="my_option")``)
instead of being a string scattered around.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

from tensordict.utils import NestedKey

__all__ = ["OptionKeys"]


@dataclass(frozen=True)
class OptionKeys:
    """Keys read and written by :class:`~torchrl_oirl.modules.OptionActor`.

    Attributes:
        observation: observation key(s) the heads read (a tuple for multi-input
            encoders, e.g. ``("image", "direction")``).
        action: the action written by the actor.
        option: the option ω_t active at step t (int64, shape ``batch``).
        prev_option: the option ω_{t-1} carried from the previous step
            (``OptionCarry`` transform puts it in the env's specs).
        is_init: ``InitTracker``'s episode-start flag (``batch + (1,)``).
        termination_prob: β_{ω_{t-1}}(s_t), probability that the previous option
            terminates in s_t (1 at episode start is *not* written here: see
            ``option_terminated``).
        option_terminated: whether a new option was drawn at t (episode start or
            termination of ω_{t-1}).
        option_log_prob: log π_Ω(ω_t | s_t) of the stored option.
        action_log_prob: log π_{ω_t}(a_t | s_t) of the stored action.
    """

    observation: NestedKey | tuple[NestedKey, ...] = "observation"
    action: NestedKey = "action"
    option: NestedKey = "option"
    prev_option: NestedKey = "prev_option"
    is_init: NestedKey = "is_init"
    termination_prob: NestedKey = "termination_prob"
    option_terminated: NestedKey = "option_terminated"
    option_log_prob: NestedKey = "option_log_prob"
    action_log_prob: NestedKey = "action_log_prob"

    @property
    def observation_keys(self) -> tuple[NestedKey, ...]:
        """The observation key(s) as a tuple: a string is one key, a tuple is several keys
        (write a nested key as a tuple inside the tuple, e.g. ``(("agent", "obs"),)``)."""
        obs = self.observation
        return (obs,) if isinstance(obs, str) else tuple(obs)

    def replace(self, **kwargs) -> "OptionKeys":
        """Return a copy with some keys renamed; unknown names raise ``ValueError``."""
        valid = {f.name for f in fields(self)}
        unknown = set(kwargs) - valid
        if unknown:
            raise ValueError(
                f"Unknown option key name(s) {sorted(unknown)}; valid names are {sorted(valid)}."
            )
        return replace(self, **kwargs)
