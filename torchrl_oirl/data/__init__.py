"""Expert demonstrations: collection, memory-mapped storage with metadata, validated loading."""
from torchrl_oirl.data.demos import (
    DemoError,
    cached_demonstrations,
    collect_demonstrations,
    load_demonstrations,
    save_demonstrations,
)

__all__ = ["DemoError", "collect_demonstrations", "save_demonstrations", "load_demonstrations",
           "cached_demonstrations"]
