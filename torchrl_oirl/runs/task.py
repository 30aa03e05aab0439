"""One transfer task's results: a source env, its targets, and the table rows each method adds.

The transfer loop (:mod:`torchrl_oirl.runs.transfer`, ``recipes/oirl_ant.py``) fills a
:class:`TransferTask`; :func:`~torchrl_oirl.runs.transfer_report.write_transfer_report` turns
one or more of them into the table, the plots and ``results.json``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

__all__ = ["TransferTask", "cell_stats", "TRACE_STEPS"]

TRACE_STEPS = 300
"""Steps of each evaluation episode's option trace a task keeps for the option-usage plot."""

DEMO_SUMMARY = ("num_trajectories", "num_transitions", "expert_return_mean", "expert_return_std")


def cell_stats(res: dict) -> dict[str, Any]:
    """The record of one table cell from an :func:`~torchrl_oirl.runs.oirl.evaluate_on` result:
    mean, std, episodes, returns (and success, route progress, option statistics, the MiniGrid mazes' option maps, the Ant
    tasks' option paths and switch proximity where present)."""
    out = {"mean": res["mean"], "std": res["std"], "episodes": res["episodes"], "returns": res["returns"]}
    for key in ("success", "progress", "options", "option_map", "option_paths", "switch_proximity"):
        if key in res:
            out[key] = res[key]
    return out


@dataclass
class TransferTask:
    """Attributes:
        source: the env the expert and the learners train on.
        targets: the envs the policies are transferred to.
        expert: the expert's metadata; ``demos``: its demonstrations' size and return.
        values: ``values[row][env]``, a :func:`cell_stats` record per method (and reference row) and env.
        histories: each method's training history (learning curves).
        traces: each method's option traces on the last env (option-usage plot).
        reward_transfer: ``reward_transfer[method][target]``, PPO on the target with the learned reward.
        paper_policies: ``paper_policies[row][env]``, the bundled paper-budget policies evaluated in this run
            (:func:`~torchrl_oirl.runs.paper_policies.paper_policy_rows`; empty when none is bundled).
    """

    source: str
    targets: list[str]
    expert: dict[str, Any] = field(default_factory=dict)
    demos: dict[str, Any] = field(default_factory=dict)
    values: dict[str, dict[str, dict]] = field(default_factory=dict)
    histories: dict[str, list[dict]] = field(default_factory=dict)
    traces: dict[str, list[list[int]]] = field(default_factory=dict)
    reward_transfer: dict[str, dict[str, dict]] = field(default_factory=dict)
    paper_policies: dict[str, dict[str, dict]] = field(default_factory=dict)

    @classmethod
    def from_demonstrations(cls, source: str, targets: Sequence[str], expert_meta: dict,
                            demo_meta: dict) -> "TransferTask":
        """A task with no rows yet, recording the expert and its demonstrations
        (:func:`~torchrl_oirl.runs.oirl.expert_demonstrations`' metadata)."""
        return cls(source, list(targets), expert_meta, {k: demo_meta[k] for k in DEMO_SUMMARY})

    @property
    def envs(self) -> list[str]:
        """Every env a policy is evaluated on: the source, then the targets."""
        return [self.source, *self.targets]

    def add_row(self, row: str, evals: dict[str, dict]) -> None:
        """``evals[env]``: :func:`~torchrl_oirl.runs.oirl.evaluate_on` results of one row's policy."""
        self.values[row] = {env: cell_stats(r) for env, r in evals.items()}

    def add_method(self, name: str, evals: dict[str, dict], history: list[dict]) -> None:
        """A trained method's row, its learning curve and its option traces on the last env."""
        self.add_row(name, evals)
        self.traces[name] = [t[:TRACE_STEPS] for t in evals[self.envs[-1]]["option_traces"]]
        self.histories[name] = history

    def record(self) -> dict[str, Any]:
        """The task's entry of ``results.json``."""
        return {"source": self.source, "targets": self.targets, "expert": self.expert, "demos": self.demos,
                "reward_transfer": self.reward_transfer, "direct_transfer": self.values,
                "paper_policies": self.paper_policies}
