"""Bundled expert policies (package data) and how to save/load an expert safely.

Each expert is ``<Env>.pt`` (policy weights and the architecture needed to rebuild it,
loaded with ``weights_only=True``) plus ``<Env>.json`` (command, seed, commit, returns).
"""
from torchrl_oirl.experts.store import bundled_experts, expert_path, load_expert, save_expert

__all__ = ["bundled_experts", "expert_path", "load_expert", "save_expert"]
