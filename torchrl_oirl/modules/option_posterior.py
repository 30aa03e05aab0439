"""q(ω | s): which option is active in a state, as a classifier (the posterior of InfoGAIL / DIAYN)."""
from __future__ import annotations

from typing import Sequence

import torch
from torch import nn
from torchrl.modules import MLP

from torchrl_oirl.keys import check_num_options

__all__ = ["OptionPosterior"]


class OptionPosterior(nn.Module):
    """Logits of q(ω | s) over the K options, from the state alone.

    Trained by cross-entropy on the (s, ω) pairs the policy over options produces; its log-probabilities
    give the mutual-information bonus log q(ω|s) − log p(ω) of
    :class:`~torchrl_oirl.trainers.OptionDiversityHook`.

    Args:
        in_features: size of a flat observation, or ``None`` when ``encoder`` is given.
        num_options: K.

    Keyword Args:
        num_cells: hidden layers of the classifier head (ReLU).
        encoder: maps the observation tensor(s) to features (e.g. the MiniGrid CNN); owned by the posterior.
        normalizer: an :class:`~torchrl_oirl.modules.ObservationNormalizer` for flat observations (shared,
            not owned: its statistics move with the policy's).

    Example:
        >>> q = OptionPosterior(5, num_options=3)
        >>> q(torch.randn(7, 5)).shape
        torch.Size([7, 3])
    """

    def __init__(self, in_features: int | None, num_options: int, *, num_cells: Sequence[int] = (64, 64),
                 encoder: nn.Module | None = None, normalizer: nn.Module | None = None):
        super().__init__()
        self.num_options = check_num_options(num_options)
        if encoder is None and (in_features is None or in_features < 1):
            raise ValueError(f"OptionPosterior needs in_features >= 1 or an encoder, got in_features={in_features}.")
        self.encoder = encoder
        # shared with the policy (its statistics are the policy's): referenced, not owned
        self._normalizer = [normalizer] if normalizer is not None else []
        features = encoder.out_features if encoder is not None else in_features
        self.head = MLP(in_features=features, out_features=self.num_options, num_cells=list(num_cells),
                        activation_class=nn.ReLU)

    def forward(self, *observations: torch.Tensor) -> torch.Tensor:
        if self.encoder is not None:
            x = self.encoder(*observations)
        else:
            if len(observations) != 1:
                raise ValueError("Without an encoder OptionPosterior reads one observation tensor, "
                                 f"got {len(observations)}; pass encoder= for multi-input observations.")
            x = observations[0]
            if self._normalizer:
                x = self._normalizer[0](x)
            x = x.to(self.head[0].weight.dtype)
        return self.head(x)
