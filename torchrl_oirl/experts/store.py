"""Save and load expert policies without unpickling arbitrary objects."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from torchrl.envs import EnvBase

from torchrl_oirl.data.demos import atomic_file
from torchrl_oirl.modules.factory import make_option_actor_critic
from torchrl_oirl.modules.option_actor import OptionActor

__all__ = ["save_expert", "load_expert", "bundled_experts", "expert_path", "EXPERT_DIR"]

EXPERT_DIR = Path(__file__).parent
EXPERT_FORMAT = 1
_FIELDS = ("env", "num_options", "arch", "actor")


def bundled_experts() -> list[str]:
    """Env names with an expert shipped in the package."""
    return sorted(p.stem for p in EXPERT_DIR.glob("*.pt"))


def _train_one(env: str) -> str:
    return f"train one with: python recipes/train_expert.py --env {env} --export {env}.pt"


def expert_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".pt" and p.is_file():
        return p
    bundled = EXPERT_DIR / f"{name_or_path}.pt"
    if bundled.is_file():
        return bundled
    raise FileNotFoundError(
        f"No expert {str(name_or_path)!r}: not a .pt file and not a bundled expert "
        f"(bundled: {', '.join(bundled_experts()) or 'none'}); pass the path of an existing .pt file or a bundled "
        f"name (recipes/train_expert.py --export writes one)."
    )


def save_expert(path: str | Path, actor: OptionActor, *, env_name: str, arch: dict[str, Any],
                metadata: dict[str, Any]) -> Path:
    """Write ``path`` (.pt) and its ``.json`` metadata. ``arch`` holds the
    :func:`make_option_actor_critic` keyword arguments that rebuild the actor.

    Each file is replaced atomically (a temporary name unique to this writer, then a rename), so a
    concurrent reader or writer never sees a half-written file, and a failed write (disk full)
    leaves the previous expert in place. The metadata is stored in the ``.pt`` too: what
    :func:`load_expert` returns always belongs to the weights it loads, even if two exports
    to one path race (the ``.json`` is the human-readable copy)."""
    path = Path(path)
    meta = json.loads(json.dumps({"env": env_name, **metadata}, default=str))  # plain types: loadable weights_only
    state = {k: v.detach().cpu().clone() for k, v in actor.state_dict().items()}
    with atomic_file(path) as tmp:
        torch.save({"format": EXPERT_FORMAT, "env": env_name, "num_options": actor.num_options,
                    "arch": dict(arch), "actor": state, "metadata": meta}, tmp)
    with atomic_file(path.with_suffix(".json")) as tmp:
        tmp.write_text(json.dumps(meta, indent=2))
    return path


def load_expert(name_or_path: str | Path, env: EnvBase, *, env_name: str | None = None) -> tuple[OptionActor, dict]:
    """Rebuild an expert's :class:`OptionActor` for ``env`` (an env already wrapped with
    ``make_option_env``); returns ``(actor, metadata)``. Fails clearly when the file is corrupt,
    unsafe, or was trained on another env (``env_name``) or with other specs."""
    path = expert_path(name_or_path)
    again = (f"re-export it ({_train_one(env_name or path.stem)}) or use a bundled expert "
             f"({', '.join(bundled_experts()) or 'none'})")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise ValueError(f"Expert file {path} is corrupt or not safely loadable ({type(err).__name__}: {err}); "
                         f"{again}.") from err
    if isinstance(blob, dict) and blob.get("kind") == "waypoint":  # a locomotion skill steered by a planner
        from torchrl_oirl.experts.waypoint import load_waypoint_expert

        return load_waypoint_expert(path, env, env_name=env_name)
    if not isinstance(blob, dict) or blob.get("format") != EXPERT_FORMAT:
        raise ValueError(f"{path} is not a torchrl-oirl expert file (format {EXPERT_FORMAT}): pass a file written by "
                         f"save_expert or recipes/train_expert.py --export, or {again}.")
    missing = [k for k in _FIELDS if k not in blob]
    if missing or not isinstance(blob["arch"], dict) or not isinstance(blob["actor"], dict):
        raise ValueError(f"Expert file {path} is incomplete (missing or malformed {missing or ['arch/actor']}); "
                         f"{again}.")
    if env_name is not None and blob["env"] != env_name:
        raise ValueError(f"Expert {path} was trained on {blob['env']!r}, not on {env_name!r}: pass an expert for "
                         f"{env_name!r} ({_train_one(env_name)}).")
    try:
        actor, _ = make_option_actor_critic(env, blob["num_options"], **blob["arch"])
    except (TypeError, ValueError) as err:
        raise ValueError(f"Expert {path} records an architecture this version cannot build ({err}); {again}.") from err
    try:
        actor.load_state_dict(blob["actor"])
    except RuntimeError as err:
        raise ValueError(
            f"Expert {path} (trained on {blob['env']!r}) does not fit this env's observation/action specs: pass an "
            f"expert trained on this env ({_train_one(env_name or blob['env'])}). Details: {err}"
        ) from err
    meta = blob.get("metadata")
    if not isinstance(meta, dict):  # experts exported before the metadata travelled in the .pt
        meta_path = path.with_suffix(".json")
        try:
            meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        except ValueError as err:
            raise ValueError(f"Expert metadata {meta_path} is corrupt ({err}); {again}.") from err
    actor.eval()
    return actor, meta
