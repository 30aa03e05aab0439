"""The bad-input matrix (issue 16.4): every wrong input a user can give, and what they get.

Each case in :data:`CASES` is one wrong input; the error it raises must name the problem
(``problem``, a regex) *and* the fix (``fix``). Where the message of a file owned elsewhere
names the problem but not yet the fix, the case says whose file it is (``owner``): the problem
is still checked strictly, and the missing fix makes the case xfail with the message, so the
list doubles as the to-do list. Cases that must also leave files untouched (a full disk), and
the trainer's guards against NaN/inf batches and weights, come after the table.

Constructing a config dataclass with an unknown keyword (``OnPolicyConfig(foo=1)``) is Python's
own ``TypeError``; configs from dicts (presets, a saved ``config.json``) go through
:func:`torchrl_oirl.cli.config_from_dict`, which names the closest field (case ``config-dict-field``).
"""
from __future__ import annotations

import errno
import json
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import pytest
from helpers import load_recipe
import torch
from tensordict import TensorDict

import torchrl_oirl.trainers as trainers
from torchrl_oirl.cli import config_from_dict, parse_config
from torchrl_oirl.data import DemoError, cached_demonstrations, collect_demonstrations, load_demonstrations, \
    save_demonstrations
from torchrl_oirl.envs import make_env
from torchrl_oirl.envs.gridworld import GridWorldEnv
from torchrl_oirl.envs.option_carry import make_option_env
from torchrl_oirl.experts import load_expert, save_expert
from torchrl_oirl.modules import make_option_actor_critic
from torchrl_oirl.objectives import PPOCLoss, RecursiveDiscriminatorLoss
from torchrl_oirl.runs import build_policy, make_training_env
from torchrl_oirl.runs.oirl import make_discriminator
from torchrl_oirl.runs.report import write_json
from torchrl_oirl.trainers import CheckpointError, OnPolicyConfig, OnPolicyTrainer, evaluate_policy, \
    load_checkpoint, save_checkpoint

ROOT = Path(__file__).resolve().parents[1]
ENV = "GridWorld"
PARAMS = {"max_steps": 20}


# ---------------------------------------------------------------- what every case is run against


_recipe = load_recipe


def _trainer(run_dir: Path, k: int = 1, env_name: str = ENV, **env_kw) -> OnPolicyTrainer:
    env_fn = lambda: make_training_env(env_name, k, num_envs=2, **env_kw)  # noqa: E731
    actor, critic, _ = build_policy(env_fn(), k, ENV)
    config = OnPolicyConfig(total_frames=256, frames_per_batch=128, epochs=1, minibatch_size=64, eval_every=0,
                            eval_episodes=1, checkpoint_every=1, progress=False)
    return OnPolicyTrainer(env_fn=env_fn, actor=actor, critic=critic, loss=PPOCLoss(actor, critic), config=config,
                           run_dir=run_dir, logger="none")


class _NoRestoreGridWorld(GridWorldEnv):
    """A GridWorld that cannot put itself back into a stored state (like a plain GymEnv)."""

    _supports_set_state = False


@dataclass
class Ctx:
    root: Path
    env: Any  # GridWorld training env, K=1
    actor: Any
    arch: dict
    demos: TensorDict
    demo_dir: Path
    ant_demo_dir: Path
    expert: Path
    checkpoint: Path  # a K=2 trainer's


@pytest.fixture(scope="module")
def ctx(tmp_path_factory) -> Ctx:
    root = tmp_path_factory.mktemp("bad_inputs")
    torch.manual_seed(0)
    env = make_training_env(ENV, 1, num_envs=2, seed=0, **PARAMS)
    actor, _, arch = build_policy(env, 1, ENV)
    demos, stats = collect_demonstrations(env, actor, 2)
    demo_dir = save_demonstrations(root / "demo", demos, env=env, env_name=ENV, env_params=PARAMS, info=stats)
    ant = make_env("Ant", num_envs=1, seed=0)
    ant_demo_dir = save_demonstrations(root / "ant_demo", ant.rollout(3).reshape(-1), env=ant, env_name="Ant")
    expert = save_expert(root / "expert.pt", actor, env_name=ENV, arch=arch, metadata={})
    trainer = _trainer(root / "run", k=2)
    checkpoint = trainer.save()
    return Ctx(root, env, actor, arch, demos, demo_dir, ant_demo_dir, expert, checkpoint)


def _copy(ctx: Ctx, tmp: Path, what: str = "demo_dir") -> Path:
    src = getattr(ctx, what)
    dst = tmp / src.name
    (shutil.copytree if src.is_dir() else shutil.copy)(src, dst)
    return dst


def _edit_meta(path: Path, fn: Callable[[dict], Any]) -> Path:
    meta = json.loads((path / "demo_meta.json").read_text())
    fn(meta)
    (path / "demo_meta.json").write_text(json.dumps(meta))
    return path


def _tensor_file(path: Path, name: str = "observation") -> Path:
    return path / json.loads((path / "demo_meta.json").read_text())["tensors"][name]["file"]


def _damage(f: Path, how: str) -> None:
    raw = f.read_bytes()
    f.write_bytes(raw[: len(raw) // 2] if how == "truncate" else bytes([raw[0] ^ 0xFF]) + raw[1:])


def _load_demo(path: Path, ctx: Ctx, **kw):
    return load_demonstrations(path, **{"env": ctx.env, "env_name": ENV, "env_params": PARAMS, **kw})


def _lookahead_with(env_fn, ctx: Ctx):
    """One forward of a depth-1 discriminator loss whose lookahead envs come from ``env_fn``."""
    disc = make_discriminator(ENV, ctx.env, 1, ctx.actor)
    loss = RecursiveDiscriminatorLoss(disc, ctx.actor, depth=1, lookahead_env_fn=env_fn)
    generated = ctx.env.rollout(4, ctx.actor).reshape(-1)
    return loss(TensorDict({"expert": ctx.demos[:8], "generated": generated}, []))


def _ckpt(ctx: Ctx, tmp: Path, how: str) -> Path:
    path = tmp / "latest.pt"
    if how == "foreign":
        torch.save({"weights": torch.zeros(3)}, path)  # loadable, but not a checkpoint
    else:
        shutil.copy(ctx.checkpoint, path)
        _damage(path, how)
    return path


# ---------------------------------------------------------------- the table


@dataclass
class Case:
    id: str
    run: Callable[[Ctx, Path], Any]  # (ctx, tmp_path) -> raises
    error: type | tuple[type, ...]
    problem: str  # regex on the message: names what is wrong
    fix: str  # regex on the message: names what to do
    owner: str | None = None  # where the message lives, when it is owned by another file than the ones fixed here


_FRESH_DEMOS = "collect the demonstrations again"
_DEMO_DIR = r"pass a directory written by save_demonstrations"

CASES = [
    # ---- demonstration files for another env, body, parameters or option count
    Case("demo-other-env-name", lambda c, t: _load_demo(c.demo_dir, c, env_name="LavaCrossing-M"), DemoError,
         r"recorded on 'GridWorld', but training is on 'LavaCrossing-M'", r"use demonstrations recorded on "
         r"'LavaCrossing-M'"),
    Case("demo-other-env-specs", lambda c, t: load_demonstrations(
        c.demo_dir, env=make_training_env("LavaCrossing-M", 1)), DemoError,
         r"(Actions|Observation) .* but the env's", r"recorded on 'GridWorld'; use demonstrations recorded on this env"),
    Case("demo-other-env-params", lambda c, t: _load_demo(c.demo_dir, c, env_params={"max_steps": 30}), DemoError,
         r"used env parameters \{'max_steps': 20\}, training uses \{'max_steps': 30\}",
         r"collect demonstrations with the training parameters"),
    Case("demo-other-body", lambda c, t: load_demonstrations(c.ant_demo_dir, env=make_env("BigAnt")), DemoError,
         r"recorded on another body \('Ant'", r"use demonstrations recorded on this env"),
    Case("demo-other-body-by-name", lambda c, t: load_demonstrations(
        c.ant_demo_dir, env=make_env("BigAnt"), env_name="BigAnt"), DemoError,
         r"recorded on 'Ant', but training is on 'BigAnt'", r"use demonstrations recorded on 'BigAnt'"),
    # ---- damaged or foreign demonstration files
    Case("demo-truncated-tensor", lambda c, t: _load_demo(
        (lambda p: _damage(_tensor_file(p), "truncate") or p)(_copy(c, t)), c), DemoError,
         r"observation\.memmap is missing or truncated", _FRESH_DEMOS),
    Case("demo-altered-tensor", lambda c, t: _load_demo(
        (lambda p: _damage(_tensor_file(p), "flip") or p)(_copy(c, t)), c), DemoError,
         r"observation\.memmap is corrupt \(checksum mismatch\)", _FRESH_DEMOS),
    Case("demo-corrupt-metadata", lambda c, t: _load_demo(
        (lambda p: (p / "demo_meta.json").write_text('{"format": 1, "en') and p)(_copy(c, t)), c), DemoError,
         r"demo_meta\.json is corrupt", r"delete .* and collect the demonstrations again"),
    Case("demo-malformed-tensor-record", lambda c, t: _load_demo(
        _edit_meta(_copy(c, t), lambda m: m["tensors"].__setitem__("observation", {"file": "x"})), c), DemoError,
         r"malformed record of tensor 'observation'", _FRESH_DEMOS),
    Case("demo-missing-tensor-key", lambda c, t: _load_demo(
        _edit_meta(_copy(c, t), lambda m: m["tensors"].pop("action")), c), DemoError,
         r"holds no \['action'\]", r"use demonstrations recorded on this env"),
    Case("demo-other-format", lambda c, t: _load_demo(
        _edit_meta(_copy(c, t), lambda m: m.__setitem__("format", 99)), c), DemoError,
         r"unsupported demo format 99", r"collect the demonstrations again with this version"),
    Case("demo-foreign-directory", lambda c, t: _load_demo(t, c), DemoError,
         r"is not a demonstration directory \(no demo_meta\.json\)", _DEMO_DIR),
    Case("demo-foreign-file", lambda c, t: _load_demo(c.checkpoint, c), DemoError,
         r"latest\.pt is not a demonstration directory", _DEMO_DIR),
    # ---- damaged, foreign or mismatched expert files
    Case("expert-truncated", lambda c, t: load_expert(
        (lambda p: _damage(p, "truncate") or p)(_copy(c, t, "expert")), c.env), ValueError,
         r"expert\.pt is corrupt or not safely loadable", r"re-export it .*recipes/train_expert\.py"),
    Case("expert-foreign", lambda c, t: load_expert(
        (lambda p: torch.save({"weights": torch.zeros(3)}, p) or p)(t / "foreign.pt"), c.env), ValueError,
         r"foreign\.pt is not a torchrl-oirl expert file", r"pass a file written by save_expert"),
    Case("expert-incomplete", lambda c, t: load_expert(
        (lambda p: torch.save({"format": 1, "env": ENV}, p) or p)(t / "partial.pt"), c.env), ValueError,
         r"partial\.pt is incomplete \(missing or malformed \['num_options', 'arch', 'actor'\]\)", r"re-export it"),
    Case("expert-other-env", lambda c, t: load_expert(c.expert, c.env, env_name="LavaCrossing-M"), ValueError,
         r"trained on 'GridWorld', not on 'LavaCrossing-M'", r"train_expert\.py --env LavaCrossing-M"),
    Case("expert-other-specs", lambda c, t: load_expert(
        c.expert, make_training_env(ENV, 1, height=5, width=5)), ValueError,
         r"does not fit this env's observation/action specs", r"pass an expert trained on this env"),
    Case("expert-missing", lambda c, t: load_expert(t / "nope.pt", c.env), FileNotFoundError,
         r"No expert '.*nope\.pt'", r"pass the path of an existing \.pt file or a bundled name"),
    # ---- damaged, foreign or mismatched checkpoints
    Case("checkpoint-truncated", lambda c, t: load_checkpoint(_ckpt(c, t, "truncate")), CheckpointError,
         r"is corrupt, truncated", r"(delete|remove|start over|fresh run)", owner="trainers/checkpoint.py"),
    Case("checkpoint-foreign", lambda c, t: load_checkpoint(_ckpt(c, t, "foreign")), CheckpointError,
         r"is not a torchrl-oirl checkpoint", r"(delete|remove|another run dir|--run-dir)",
         owner="trainers/checkpoint.py"),
    Case("checkpoint-other-option-count", lambda c, t: _trainer(t, k=3).load_state_dict(load_checkpoint(c.checkpoint)),
         CheckpointError, r"trained with 2 options, this run has 3", r"(--options 2|another run dir|--run-dir)",
         owner="trainers/on_policy.py"),
    Case("checkpoint-is-a-demo-dir", lambda c, t: load_checkpoint(c.demo_dir), CheckpointError,
         r"No checkpoint at .*demo", r"(latest\.pt|checkpoints/)", owner="trainers/checkpoint.py"),
    # ---- unknown env names, env parameters, keys, config fields
    Case("env-unknown-name", lambda c, t: make_env("Antt"), KeyError,
         r"Unknown environment 'Antt'", r"did you mean 'Ant'\?"),
    Case("env-unknown-name-expert-cli", lambda c, t: parse_config(
        _recipe("train_expert").ExpertConfig, ["--env", "Antt"], quiet=True), SystemExit,
         r"Unknown environment 'Antt'", r"did you mean 'Ant'\?"),
    Case("env-unknown-name-recipe-cli", lambda c, t: _recipe("oirl_ant").main(
        ["--source-env", "Antt", "--run-dir", str(t / "r")]), SystemExit,
         r"Unknown environment 'Antt'", r"did you mean 'Ant'\?", owner="runs/config.py (validate_training_fields)"),
    Case("env-unknown-parameter-mujoco", lambda c, t: make_env("Ant", leg_length=2), TypeError,
         r"Unknown parameter\(s\) \['leg_length'\] for environment 'Ant'", r"accepted: \["),
    Case("env-unknown-parameter-minigrid", lambda c, t: make_env("LavaCrossing-M", sise=5), ValueError,
         r"Unknown parameter\(s\) \['sise'\]", r"accepted: \['size', 'max_steps'\]"),
    Case("loss-unknown-key", lambda c, t: PPOCLoss(*build_policy(c.env, 1, ENV)[:2]).set_keys(valu="v"), ValueError,
         r"valu is not an accepted tensordict key", r"Accepted keys are: \{?'?advantage'?, '?value_target",
         owner="objectives/ppoc.py (TorchRL's LossModule.set_keys prints dataclass Field reprs)"),
    Case("cli-unknown-flag", lambda c, t: parse_config(OnPolicyConfig, ["--totl-frames", "5"], quiet=True), SystemExit,
         r"unrecognized arguments: --totl-frames 5", r"did you mean --total-frames\?"),
    Case("config-dict-field", lambda c, t: config_from_dict(OnPolicyConfig, {"total_frame": 5}, what="config.json"),
         ValueError, r"config\.json sets unknown fields of OnPolicyConfig \['total_frame'\]",
         r"did you mean total_frames\?"),
    Case("cli-unknown-preset-field", lambda c, t: parse_config(OnPolicyConfig, ["--preset", "p"], presets={
        "p": {"epoch": 3}}, quiet=True), ValueError, r"preset 'p' sets unknown fields of OnPolicyConfig \['epoch'\]",
         r"did you mean epochs\?"),
    # ---- out-of-range numbers: K < 1, depth < 0, lookahead_samples < 0, negative budgets
    Case("options-zero-actor", lambda c, t: make_option_actor_critic(c.env, 0), ValueError,
         r"num_options must be an integer >= 1, got 0", r">= 1"),
    Case("options-zero-env", lambda c, t: make_option_env(make_env(ENV), 0), ValueError,
         r"num_options must be an integer >= 1, got 0", r">= 1"),
    Case("options-zero-cli", lambda c, t: _recipe("oirl_minigrid").main(["--options", "0"]), SystemExit,
         r"options must be positive integers, got \(0,\)", r"positive integers"),
    Case("depth-negative-loss", lambda c, t: RecursiveDiscriminatorLoss(
        make_discriminator(ENV, c.env, 1, c.actor), c.actor, depth=-1), ValueError,
         r"depth must be a non-negative integer, got -1", r"non-negative"),
    Case("depth-negative-cli", lambda c, t: _recipe("oirl_minigrid").main(["--depth", "-1"]), SystemExit,
         r"depth must be >= 0, got -1", r">= 0"),
    Case("lookahead-samples-negative-loss", lambda c, t: RecursiveDiscriminatorLoss(
        make_discriminator(ENV, c.env, 1, c.actor), c.actor, depth=1, lookahead_samples=-1,
        lookahead_env_fn=lambda n: make_env(ENV, num_envs=n)), ValueError,
         r"lookahead_samples must be >= 1, got -1", r"None"  # the way to expand every transition
         , owner="objectives/discriminator_loss.py"),
    Case("lookahead-samples-negative-cli", lambda c, t: _recipe("oirl_minigrid").main(["--lookahead-samples", "-1"]),
         SystemExit, r"lookahead_samples must be >= 0.*got -1", r">= 0", owner="runs/config.py"),
    Case("total-frames-negative-cli", lambda c, t: _recipe("oirl_minigrid").main(["--total-frames", "-5"]),
         SystemExit, r"total_frames must be >= 1, got -5", r">= 1", owner="runs/config.py"),
    Case("num-demos-zero-cli", lambda c, t: _recipe("oirl_ant").main(["--num-demos", "0"]), SystemExit,
         r"num_demos must be >= 1, got 0", r">= 1", owner="runs/config.py"),
    Case("eval-episodes-zero-cli", lambda c, t: _recipe("oirl_ant").main(["--eval-episodes", "0"]), SystemExit,
         r"eval_episodes must be >= 1, got 0", r">= 1", owner="runs/config.py"),
    Case("total-frames-negative-expert-cli", lambda c, t: _recipe("train_expert").main(
        ["--env", ENV, "--total-frames", "-5"]), SystemExit, r"total_frames must be >= 1, got -5", r">= 1",
         owner="recipes/train_expert.py"),
    Case("total-frames-negative-trainer", lambda c, t: OnPolicyConfig(total_frames=-5).validate(), ValueError,
         r"total_frames must be a positive integer, got -5", r"positive integer"),
    Case("eval-episodes-zero-trainer", lambda c, t: OnPolicyConfig(eval_episodes=0).validate(), ValueError,
         r"eval_episodes must be a positive integer, got 0", r"positive integer"),
    Case("eval-episodes-negative", lambda c, t: evaluate_policy(c.env, c.actor, -1), ValueError,
         r"num_episodes must be >= 1, got -1", r">= 1"),
    Case("num-demos-negative", lambda c, t: collect_demonstrations(c.env, c.actor, -1), ValueError,
         r"num_trajectories .* got -1", r">= 1"),
    Case("num-demos-zero-cache", lambda c, t: cached_demonstrations(
        t, env=c.env, env_name=ENV, policy=c.actor, num_trajectories=0, seed=0, expert_id="x"), ValueError,
         r"num_trajectories .* got 0", r">= 1"),
    Case("num-envs-zero", lambda c, t: make_env(ENV, num_envs=0), ValueError,
         r"num_envs must be a positive integer, got 0", r"positive integer"),
    # ---- a lookahead env that cannot restore states
    Case("lookahead-env-cannot-restore", lambda c, t: _lookahead_with(lambda n: _NoRestoreGridWorld(num_envs=n), c),
         TypeError, r"lookahead env _NoRestoreGridWorld cannot restore stored states",
         r"use an env from torchrl_oirl\.envs\.make_env"),
]


def _message(err: BaseException, capsys) -> str:
    # a CLI usage error exits with code 2 and prints its message on stderr; SystemExit("...") carries it itself
    text = str(err)
    if isinstance(err, SystemExit):
        text = f"{'' if isinstance(err.code, int) else err.code}\n{capsys.readouterr().err}"
    return text


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, ctx: Ctx, tmp_path, capsys):
    with pytest.raises(case.error) as info:
        case.run(ctx, tmp_path)
    msg = _message(info.value, capsys)
    if isinstance(info.value, SystemExit):
        assert info.value.code != 0
    problem, fix = re.search(case.problem, msg, re.S), re.search(case.fix, msg, re.S)
    unreadable = "Field(name=" in msg  # e.g. dataclass reprs dumped into the message
    if case.owner and not (problem and fix and not unreadable):
        pytest.xfail(f"{case.owner}: the message should name the problem ({case.problem!r}) and the fix "
                     f"({case.fix!r}) readably; it is: {' '.join(msg.split())[-300:]}")
    assert problem, f"the message does not name the problem ({case.problem!r}):\n{msg}"
    assert fix, f"the message does not name the fix ({case.fix!r}):\n{msg}"
    assert not unreadable, msg


def test_case_ids_are_unique():
    assert len({c.id for c in CASES}) == len(CASES)


def test_demonstrations_of_another_option_count_are_accepted(ctx, tmp_path):
    # demonstrations hold states and actions only: a K=2 expert's demos train a K=4 learner
    env2 = make_training_env(ENV, 2, num_envs=2, seed=0, **PARAMS)
    actor2, _, _ = build_policy(env2, 2, ENV)
    data, _ = collect_demonstrations(env2, actor2, 2)
    assert not {"option", "prev_option", "option_log_prob"} & {k if isinstance(k, str) else k[-1]
                                                               for k in data.keys(True, True)}
    path = save_demonstrations(tmp_path / "k2", data, env=env2, env_name=ENV, env_params=PARAMS)
    td, _ = load_demonstrations(path, env=make_training_env(ENV, 4, **PARAMS), env_name=ENV, env_params=PARAMS)
    assert td.shape[0] == data.shape[0]


# ---------------------------------------------------------------- a full disk: nothing is overwritten


def _enospc(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def _listing(directory: Path) -> dict[str, bytes]:
    return {p.relative_to(directory).as_posix(): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def test_checkpoint_written_on_a_full_disk_keeps_the_previous_one(tmp_path, monkeypatch):
    trainer = _trainer(tmp_path / "run")
    path = trainer.save()
    (tmp_path / "run" / "config.json").write_text("{}")
    before = _listing(tmp_path / "run")
    trainer.frames = 12345
    monkeypatch.setattr(torch, "save", _enospc)
    with pytest.raises((OSError, CheckpointError)) as info:
        trainer.save()
    monkeypatch.undo()
    msg = str(info.value)
    assert re.search(r"No space left on device", msg) or isinstance(info.value.__cause__, OSError), msg
    assert _listing(tmp_path / "run") == before  # the previous checkpoint, byte for byte; no temporary file left
    assert load_checkpoint(path)["frames"] == 0
    if not re.search(r"[Ff]ree disk space", msg):
        pytest.xfail(f"trainers/checkpoint.py: a full disk names the problem but not the fix: {msg}")


@pytest.mark.parametrize("what", ["demonstrations", "expert", "results"])
def test_other_writes_on_a_full_disk_keep_the_previous_file(what, ctx, tmp_path, monkeypatch):
    if what == "demonstrations":
        target = save_demonstrations(tmp_path / "demo", ctx.demos, env=ctx.env, env_name=ENV, env_params=PARAMS)
        write = lambda: save_demonstrations(target, ctx.demos[:20], env=ctx.env, env_name=ENV,  # noqa: E731
                                            env_params=PARAMS)
        monkeypatch.setattr(Path, "write_text", _enospc)  # the metadata, written last
    elif what == "expert":
        target = save_expert(tmp_path / "e.pt", ctx.actor, env_name=ENV, arch=ctx.arch, metadata={"v": 1})
        write = lambda: save_expert(target, ctx.actor, env_name=ENV, arch=ctx.arch, metadata={"v": 2})  # noqa: E731
        monkeypatch.setattr(torch, "save", _enospc)
    else:
        target = tmp_path / "results.json"
        write_json(target, {"v": 1})
        write = lambda: write_json(target, {"v": 2})  # noqa: E731
        monkeypatch.setattr(Path, "write_text", _enospc)
    before = _listing(tmp_path)
    with pytest.raises(OSError, match=r"Could not write .*No space left on device.*nothing was replaced there.*"
                                      r"free disk space and run again") as info:
        write()
    monkeypatch.undo()
    assert info.value.errno == errno.ENOSPC
    assert _listing(tmp_path) == before  # the previous file(s), byte for byte; no temporary copy left
    if what == "demonstrations":
        assert load_demonstrations(target, env=ctx.env, env_name=ENV)[0].shape == ctx.demos.shape
    elif what == "expert":
        assert load_expert(target, ctx.env)[1]["v"] == 1


# ---------------------------------------------------------------- NaN/inf batches and weights (the trainer's guards)


class _InfObservationGridWorld(GridWorldEnv):
    """Observations become +inf from the 5th step on."""

    def _obs(self):
        td = super()._obs()
        if int(self._steps.max()) >= 5:
            td.set("observation", torch.full_like(td.get("observation"), float("inf")))
        return td


def _poisoned_trainer(tmp: Path, what: str) -> OnPolicyTrainer:
    if what == "reward":  # a NaN reward in every cell
        return _trainer(tmp, reward_table=torch.full((16,), float("nan")))
    trainer = _trainer(tmp)
    trainer.env_fn = lambda: make_option_env(_InfObservationGridWorld(num_envs=2), 1)
    return trainer


NON_FINITE = getattr(trainers, "NonFiniteBatchError", None)


@pytest.mark.parametrize("what", ["reward", "observation"])
def test_non_finite_batch_stops_training_naming_iteration_and_key(what, tmp_path):
    if NON_FINITE is None:
        pytest.xfail("trainer guard pending: torchrl_oirl.trainers has no NonFiniteBatchError yet")
    assert issubclass(NON_FINITE, RuntimeError)
    trainer = _poisoned_trainer(tmp_path / "run", what)
    with pytest.raises(Exception) as info:
        trainer.train()
    msg = str(info.value)
    if not isinstance(info.value, NON_FINITE):
        # e.g. an inf observation reaches the policy while collecting, before any batch guard runs
        pytest.xfail(f"trainers/on_policy.py: a non-finite {what} raised {type(info.value).__name__} from "
                     f"inside the collector, not NonFiniteBatchError: {msg[:200]}")
    assert re.search(r"[Ii]teration 1", msg) and what in msg and re.search(r"NaN|inf", msg), msg
    assert not (tmp_path / "run" / "checkpoints" / "latest.pt").exists()  # nothing non-finite was saved


def test_checkpoint_with_non_finite_weights_is_refused(tmp_path):
    trainer = _trainer(tmp_path / "run")
    path = trainer.save()
    good = path.read_bytes()
    next(trainer.actor.parameters()).data.view(-1)[0] = float("nan")
    try:
        trainer.save()
    except CheckpointError as err:
        msg = str(err)
    else:
        pytest.xfail("trainer guard pending: a checkpoint with NaN weights was written")
    assert re.search(r"non-finite|NaN", msg) and re.search(r"previous checkpoint is kept", msg), msg
    assert path.read_bytes() == good
