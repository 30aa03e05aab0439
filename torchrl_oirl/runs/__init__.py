"""Pieces the recipes share: env families' training defaults, building and training a policy."""
from torchrl_oirl.runs.common import (
    FamilyDefaults,
    build_policy,
    env_family,
    family_defaults,
    git_commit,
    make_training_env,
    trainer_config,
)

__all__ = ["FamilyDefaults", "build_policy", "env_family", "family_defaults", "git_commit", "make_training_env",
           "trainer_config"]
