"""Save and load expert policies without unpickling arbitrary objects."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from torchrl.envs import EnvBase

from torchrl_oirl.modules.factory import make_option_actor_critic
from torchrl_oirl.modules.option_actor import OptionActor

__all__ = ["save_expert", "load_expert", "bundled_experts", "expert_path", "EXPERT_DIR"]

EXPERT_DIR = Path(__file__).parent
EXPERT_FORMAT = 1


def bundled_experts() -> list[str]:
    """Env names with an expert shipped in the package."""
    return sorted(p.stem for p in EXPERT_DIR.glob("*.pt"))


def expert_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".pt" and p.is_file():
        return p
    bundled = EXPERT_DIR / f"{name_or_path}.pt"
    if bundled.is_file():
        return bundled
    raise FileNotFoundError(
        f"No expert {str(name_or_path)!r}: not a .pt file and not a bundled expert "
        f"(bundled: {', '.join(bundled_experts()) or 'none'})."
    )


def save_expert(path: str | Path, actor: OptionActor, *, env_name: str, arch: dict[str, Any],
                metadata: dict[str, Any]) -> Path:
    """Write ``path`` (.pt) and its ``.json`` metadata. ``arch`` holds the
    :func:`make_option_actor_critic` keyword arguments that rebuild the actor."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().clone() for k, v in actor.state_dict().items()}
    torch.save({"format": EXPERT_FORMAT, "env": env_name, "num_options": actor.num_options,
                "arch": dict(arch), "actor": state}, path)
    path.with_suffix(".json").write_text(json.dumps({"env": env_name, **metadata}, indent=2, default=str))
    return path


def load_expert(name_or_path: str | Path, env: EnvBase, *, env_name: str | None = None) -> tuple[OptionActor, dict]:
    """Rebuild an expert's :class:`OptionActor` for ``env`` (an env already wrapped with
    ``make_option_env``); returns ``(actor, metadata)``. Fails clearly when the file is corrupt,
    unsafe, or was trained on another env (``env_name``) or with other specs."""
    path = expert_path(name_or_path)
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise ValueError(f"Expert file {path} is corrupt or not safely loadable ({type(err).__name__}: {err}).") from err
    if not isinstance(blob, dict) or blob.get("format") != EXPERT_FORMAT:
        raise ValueError(f"{path} is not a torchrl-oirl expert file (format {EXPERT_FORMAT}).")
    if env_name is not None and blob["env"] != env_name:
        raise ValueError(f"Expert {path} was trained on {blob['env']!r}, not on {env_name!r}.")
    actor, _ = make_option_actor_critic(env, blob["num_options"], **blob["arch"])
    try:
        actor.load_state_dict(blob["actor"])
    except RuntimeError as err:
        raise ValueError(
            f"Expert {path} does not fit this env's observation/action specs: {err}"
        ) from err
    meta_path = path.with_suffix(".json")
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    actor.eval()
    return actor, meta
