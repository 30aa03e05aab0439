# W&B sweep: number of options x deliberation cost x recursion depth on Ant -> BigAnt / Amputated Ant.
#
#   wandb sweep recipes/sweeps/oirl_ant.yaml        # prints  wandb agent <entity>/<project>/<sweep id>
#   wandb agent <entity>/<project>/<sweep id>        # on as many machines as you like
#
# Run from the repository root. Each sweep run calls the recipe once with one value of each
# parameter (one K per run) and --logger wandb. Parameter names are the recipe's config fields
# spelled as its command-line flags (`deliberation-cost` is the field `deliberation_cost`):
# W&B passes them as `--name=value`. Without an API key the runs are offline (`wandb sync` later).
#
# The command goes through /bin/sh so that every sweep run gets its own --run-dir
# (runs/oirl_ant/sweep/$WANDB_RUN_ID, set by the agent): the recipe resumes whatever checkpoint
# its run dir holds, and runs of a sweep must never resume each other's.
program: recipes/oirl_ant.py
name: oirl-ant-transfer
project: torchrl-oirl
method: grid
metric:
  # mean direct-transfer return over the target bodies (torchrl_oirl.runs.transfer.evaluate_transfer logs it)
  name: transfer/return_mean
  goal: maximize
parameters:
  options:
    values: [1, 2, 4]
  deliberation-cost:
    values: [0.0, 0.01, 0.1, 0.5]
  depth:
    values: [0, 1, 2]
  total-frames:
    value: 61440
  seed:
    value: 0
  progress:
    value: false
command:
  - /bin/sh
  - -c
  - exec python recipes/oirl_ant.py --logger wandb --run-dir "runs/oirl_ant/sweep/$WANDB_RUN_ID" "$@"
  - oirl_ant
  - ${args}
