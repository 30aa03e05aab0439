"""What the package's losses share on top of TorchRL's ``LossModule``."""
from __future__ import annotations

from torch import nn
from torchrl.objectives import LossModule

from torchrl_oirl.objectives.keys import check_key_names

__all__ = ["OIRLLossModule"]


class OIRLLossModule(LossModule):
    """A ``LossModule`` whose ``set_keys`` names the closest accepted key on a typo, and which can read
    modules it does not own (:meth:`_reference`): their parameters are not the loss's (an optimiser over
    ``loss.parameters()`` leaves them alone), yet ``.to()`` / ``.double()`` move them with the loss."""

    def set_keys(self, **kwargs) -> None:
        check_key_names(self, kwargs)
        super().set_keys(**kwargs)

    def _reference(self, name: str, module: nn.Module) -> None:
        # a plain dict attribute: nn.Module registers neither it nor what it holds
        self.__dict__.setdefault("_referenced", {})[name] = module

    def _referenced_module(self, name: str) -> nn.Module:
        return self.__dict__["_referenced"][name]

    def _apply(self, fn):
        super()._apply(fn)
        for module in self.__dict__.get("_referenced", {}).values():
            module._apply(fn)
        return self
