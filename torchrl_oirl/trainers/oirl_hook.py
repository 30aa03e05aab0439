"""oIRL's discriminator step as a batch hook of the on-policy trainer.

On every collected batch: ``steps`` updates of the discriminator on balanced expert vs
generated transitions (full batch by default, as in the paper), then the batch's reward is
relabelled with the learned r_ω before advantages are computed. Optionally the generated side also
holds transitions of past batches (AIRL's "fusion"), so the discriminator is not trained against the
current policy alone.
"""
from __future__ import annotations

from collections import deque

import torch
from tensordict import TensorDict, TensorDictBase

from torchrl_oirl.objectives.discriminator_loss import RecursiveDiscriminatorLoss
from torchrl_oirl.objectives.oirl import OIRLLoss

__all__ = ["DiscriminatorHook"]


class DiscriminatorHook:
    """Train the discriminator on (expert, this batch), then relabel the batch.

    Args:
        discriminator_loss: :class:`RecursiveDiscriminatorLoss`.
        oirl_loss: :class:`OIRLLoss` (its :meth:`relabel` writes the learned reward).
        expert: flat expert transitions (e.g. from :func:`torchrl_oirl.data.load_demonstrations`).

    Keyword Args:
        lr, adam_eps: the discriminator's Adam (paper: 1e-3, 1e-5).
        steps: discriminator updates per batch.
        minibatch_size: ``None`` (default) = full batch, as the recursive loss wants.
        replay_batches: ``0`` (default, the paper) trains against this batch only; ``n > 0`` keeps the last ``n``
            batches' transitions (what the loss reads of them, :meth:`RecursiveDiscriminatorLoss.generated_keys`)
            and adds as many of them, drawn uniformly, to this batch's on the generated side, their log π
            recomputed under the current policy (:meth:`RecursiveDiscriminatorLoss.rescore`): AIRL's reference
            code's ``fusion=True`` (a buffer of past policies' paths, as many old as new per fit), so the
            discriminator does not tell the expert from the latest policy alone. The replay is part of
            :meth:`state_dict`, so a resumed run draws from the same past, and its checkpoints grow with it: on
            Ant-Maze ~0.9 kB a transition, ~2.1 kB with the lookahead's simulator state (depth > 0) — 18 / 43 MB
            for 10 batches of 2,048.
    """

    name = "discriminator"

    def __init__(self, discriminator_loss: RecursiveDiscriminatorLoss, oirl_loss: OIRLLoss, expert: TensorDictBase,
                 *, lr: float = 1e-3, adam_eps: float = 1e-5, steps: int = 1, minibatch_size: int | None = None,
                 replay_batches: int = 0):
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}.")
        if not isinstance(replay_batches, int) or replay_batches < 0:
            raise ValueError(f"replay_batches must be an integer >= 0 (0 trains against this batch only), "
                             f"got {replay_batches!r}.")
        if expert.ndim != 1 or expert.shape[0] == 0:
            raise ValueError(f"expert must be a non-empty flat batch of transitions, got shape {tuple(expert.shape)}.")
        self.loss = discriminator_loss
        self.oirl_loss = oirl_loss
        self.expert = expert
        self.steps = steps
        self.minibatch_size = minibatch_size
        self.optimizer = torch.optim.Adam(discriminator_loss.discriminator.parameters(), lr=lr, eps=adam_eps)
        self.replay_batches = replay_batches
        # the last replay_batches batches, oldest first (a deque of whole batches: a checkpoint holds only what
        # was collected, in order, where a preallocated storage would also hold its unwritten rows)
        self.replay: deque[TensorDictBase] = deque(maxlen=replay_batches or None)

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        generated = self._with_replay(batch.reshape(-1))
        n = generated.shape[0]
        sums: dict[str, float] = {}
        count = 0
        for _ in range(self.steps):
            # balanced: as many expert transitions as generated ones
            expert = self.expert[torch.randint(0, self.expert.shape[0], (n,))].to(generated.device)
            chunks = [slice(0, n)] if self.minibatch_size is None else [
                slice(i, i + self.minibatch_size) for i in range(0, n, self.minibatch_size)]
            perm = torch.randperm(n) if self.minibatch_size is not None else None
            for sl in chunks:
                gen = generated if perm is None else generated[perm[sl]]
                exp = expert if perm is None else expert[perm[sl]]
                out = self.loss(self._pair(exp, gen))
                self.optimizer.zero_grad(set_to_none=True)
                out["loss_discriminator"].backward()
                self.optimizer.step()
                for k, v in out.items():
                    sums[k] = sums.get(k, 0.0) + float(v.detach())
                count += 1
        self.oirl_loss.relabel(batch)
        metrics = {f"disc/{k}": v / count for k, v in sums.items()}
        metrics["disc/learned_reward_mean"] = float(batch.get(self.oirl_loss.tensor_keys.reward).mean())
        metrics["train/env_reward_mean"] = float(batch.get(self.oirl_loss.tensor_keys.env_reward).mean())
        if self.replay_batches:
            metrics["disc/replay_transitions"] = float(sum(b.shape[0] for b in self.replay))
        return metrics

    def _with_replay(self, current: TensorDictBase) -> TensorDictBase:
        """The generated side: ``current``, and with a replay as many past transitions (drawn before ``current``
        joins the replay, as AIRL's fusion does), rescored under the current policy."""
        if self.replay_batches == 0:
            return current
        kept = current.select(*self.loss.generated_keys())
        past = None
        if self.replay:
            held = torch.cat(list(self.replay))
            past = self.loss.rescore(held[torch.randint(0, held.shape[0], (kept.shape[0],))])
        self.replay.append(kept.clone())  # the oldest batch leaves once replay_batches are held
        return kept if past is None else torch.cat([kept, past])

    def _pair(self, expert: TensorDictBase, generated: TensorDictBase) -> TensorDictBase:
        """The loss's input, under the loss's own keys."""
        keys = self.loss.tensor_keys
        td = TensorDict({}, batch_size=[], device=generated.device)
        td.set(keys.expert, expert)
        td.set(keys.generated, generated)
        return td

    def state_dict(self) -> dict:
        state = {"discriminator": self.loss.discriminator.state_dict(), "optimizer": self.optimizer.state_dict(),
                 "replay_batches": self.replay_batches}
        if self.replay_batches:
            state["replay"] = [b.to_dict() for b in self.replay]  # plain tensors: loads with weights_only
        return state

    def load_state_dict(self, state: dict) -> None:
        saved = state.get("replay_batches", 0)  # checkpoints from before the replay trained without one
        if saved != self.replay_batches:
            raise ValueError(f"the checkpoint's discriminator trained with replay_batches={saved}, this run has "
                             f"{self.replay_batches}: resume it with replay_batches={saved}, or use another run dir.")
        self.loss.discriminator.load_state_dict(state["discriminator"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.replay.clear()
        for b in state.get("replay", ()):
            self.replay.append(TensorDict(b).auto_batch_size_(batch_dims=1))
