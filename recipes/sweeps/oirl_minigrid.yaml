# W&B sweep: number of options x deliberation cost x recursion depth on LavaCrossing-M -> LavaCrossing-R.
#
#   wandb sweep recipes/sweeps/oirl_minigrid.yaml   # prints  wandb agent <entity>/<project>/<sweep id>
#   wandb agent <entity>/<project>/<sweep id>
#
# Run from the repository root. Each sweep run trains one K on one task with --logger wandb and
# logs transfer/return_mean (the return on LavaCrossing-R). Parameter names are the recipe's
# config fields spelled as its command-line flags (W&B passes them as `--name=value`); each
# sweep run gets its own run directory (runs/oirl_minigrid/sweep-<id>/<run id>).
# Use `tasks: {value: FlowerMaze}` for FlowerMaze-R -> FlowerMaze-T.
program: recipes/oirl_minigrid.py
name: oirl-minigrid-transfer
project: torchrl-oirl
method: bayes
metric:
  name: transfer/return_mean
  goal: maximize
parameters:
  tasks:
    value: LavaCrossing
  options:
    values: [1, 2, 4]
  deliberation-cost:
    distribution: log_uniform_values
    min: 0.001
    max: 1.0
  depth:
    values: [0, 1, 2]
  total-frames:
    value: 100352
  seed:
    values: [0, 1, 2]
  progress:
    value: false
command:
  - ${env}
  - ${interpreter}
  - ${program}
  - --logger
  - wandb
  - ${args}
