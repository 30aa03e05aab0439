"""Builders the recipes call, one concept per module:

- ``common``: env families' training defaults, training envs, policies, trainer settings, collectors;
- ``option_settings``: how the policy over options is trained (:class:`OptionSettings`);
- ``config``: :class:`~torchrl_oirl.runs.config.OIRLTrainingConfig`, the settings every oIRL recipe shares;
- ``oirl``: one oIRL run (``build_oirl`` / ``train_oirl``), expert demonstrations, evaluation on an env;
- ``experts``: which expert each source env's demonstrations come from;
- ``methods``: the table's row names, recursion depths and run dirs;
- ``task``: :class:`~torchrl_oirl.runs.task.TransferTask`, one transfer task's results;
- ``transfer``: the transfer loop the recipes share (train each method, run it on the targets);
- ``transfer_report``: the transfer table, plots and ``results.json``;
- ``report`` / ``curves``: table formatting, CSV/JSON writers, plots, learning curves;
- ``logs``: results to the run's logger (CSV / W&B); ``sweep``: run dirs under a W&B sweep agent;
- ``entry``: a recipe's command-line entry.
"""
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
