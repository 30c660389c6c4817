"""Bad input: a catalogue of wrong values, each refused at once with one line naming it, exit 2.

Most cases run each command's real Hydra task function in-process on a composed config (the
same function ``python -m ...`` calls), which is fast; one subprocess per entry point then
proves the exit code and the absence of a traceback end to end.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from bc_lightning import conf_dir

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cnn_ckpt(tmp_path_factory) -> Path:
    """A real (untrained) CNN imitator checkpoint, for the wrong-model cases."""
    import lightning as L

    from bc_lightning.models import CNNImitator

    path = tmp_path_factory.mktemp("ckpt") / "cnn.ckpt"
    trainer = L.Trainer(max_steps=0, logger=False, enable_checkpointing=False, enable_progress_bar=False)
    trainer.strategy.connect(CNNImitator(n_actions=4, game="Breakout"))
    trainer.save_checkpoint(path)
    return path


@pytest.fixture
def a_file(tmp_path) -> Path:
    p = tmp_path / "a_file.txt"
    p.write_text("not a folder\n")
    return p


#: (command, overrides, text the one-line message must contain). ``{ckpt}`` / ``{file}`` are
#: filled from the fixtures above.
CATALOGUE = [
    ("train", ["data.verify=bogus"], "bogus"),
    ("train", ["data.protocol.trajectories=-5"], "-5"),
    ("train", ["data.protocol.trajectories=0"], "data.protocol.trajectories=0"),
    ("train", ["data.protocol.trajectories=5"], "data.protocol.trajectories=5"),
    ("train", ["data.protocol.max_steps=0"], "data.protocol.max_steps=0"),
    ("train", ["data.protocol.sticky_p=-0.1"], "-0.1"),
    ("train", ["data.protocol.conditions=[[0,0]]"], "[[0, 0]]"),
    ("train", ["data.protocol.terminal_on_life_loss=maybe"], "maybe"),
    ("train", ["data.protocol.seed=-3"], "-3"),
    ("train", ["data.n_envs=0"], "data.n_envs=0"),
    ("train", ["data.workers=-1"], "data.workers=-1"),
    ("train", ["data.batch_size=0"], "data.batch_size=0"),
    ("train", ["data.split.val_fraction=1.5"], "1.5"),
    ("train", ["data.train_trajectories=0"], "data.train_trajectories=0"),
    ("train", ["data.cache_root={file}"], "a_file.txt"),
    ("train", ["eval.interpolatory.seed=0"], "eval.interpolatory.seed=0"),
    ("train", ["eval.extrapolatory.sticky_p=1.5"], "1.5"),
    ("train", ["eval.interpolatory.episodes=0"], "eval.interpolatory.episodes=0"),
    ("train", ["eval.extrapolatory.conditions=[[-5,1]]"], "-5"),
    ("train", ["eval.extrapolatory.max_steps=0"], "max_steps=0"),
    ("train", ["callbacks.algorithm1.n_envs=0"], "n_envs=0"),
    ("train", ["epochs=0"], "epochs=0"),
    ("train", ["+trainer.limit_train_batches=0"], "limit_train_batches=0"),
    ("train", ["trainer.precision=fp8"], "fp8"),
    ("train", ["model=separate", "trainer.max_epochs=2"], "trainer.max_epochs=2"),
    ("train", ["model.lr=-1"], "model.lr=-1"),
    ("train", ["model.latent_dim=0"], "model.latent_dim=0"),
    ("train", ["seed=-1"], "seed=-1"),
    ("train", ["torch_threads=0"], "torch_threads=0"),
    ("train", ["game.name=Tetris"], "Tetris"),
    ("train", ["player=file", "player.path=/nonexistent/agent.zip"], "/nonexistent/agent.zip"),
    ("generate", ["+data.protocl.sticky_p=0.1"], "data.protocl is not a setting"),
    ("generate", ["+data.protocol.stickyp=0.1"], "did you mean data.protocol.sticky_p?"),
    ("train", ["+model.lrr=0.1"], "did you mean model.lr?"),
    ("train", ["+trainer.max_epoch=3"], "did you mean trainer.max_epochs?"),
    ("evaluate", ["checkpoints=[{ckpt}]", "+eval.interpolatory.episode=3"], "eval.interpolatory.episode"),
    ("train", ["+sed=3"], "did you mean seed?"),
    ("train", ["player.policy=boltzmann"], "player.policy='boltzmann'"),
    ("train", ["player.temperature=0.5"], "player.temperature=0.5"),
    ("train", ["player.policy=sample", "player.temperature=0"], "player.temperature=0"),
    ("train", ["player.policy=epsilon", "player.epsilon=1.5"], "player.epsilon=1.5"),
    ("generate", ["player.policy=sample", "player.epsilon=0.1"], "player.epsilon=0.1"),
    ("train", ["ckpt_path=/nonexistent/last.ckpt"], "/nonexistent/last.ckpt"),
    ("train", ["model=combined", "ckpt_path={ckpt}"], "cnn checkpoint"),
    ("generate", ["trajectories=-5"], "-5"),
    ("generate", ["data.verify=bogus"], "bogus"),
    ("evaluate", ["checkpoints=[]"], "checkpoints=[]"),
    ("evaluate", ["checkpoints=[/nonexistent/a.ckpt]"], "/nonexistent/a.ckpt"),
    ("evaluate", ["checkpoints=[{ckpt}]", "conditions=[sideways]"], "sideways"),
    ("evaluate", ["checkpoints=[{ckpt}]", "eval.extrapolatory.sticky_p=1.5"], "1.5"),
    ("evaluate", ["checkpoints=[{ckpt}]", "eval.extrapolatory.seed=0"], "eval.extrapolatory.seed=0"),
    ("synthesize", [], "ckpt is required: pass ckpt=<value>"),
    ("synthesize", ["ckpt={ckpt}", "prior=uniform"], "uniform"),
    ("train", ["rules.sticky_p=1"], "rules.sticky_p=1"),
    ("generate", ["rules.max_steps=0"], "rules.max_steps=0"),
    ("generate", ["data.env_backend=gpu"], "expected one of [python, ale_vector]"),
    ("train", ["data.targets=pi"], "expected one of [selected, distribution]"),
    ("train", ["data.source=dataset", "data.targets=distribution"], "data.targets='distribution'"),
    ("train", ["callbacks.algorithm1.env_backend=gpu"], "env_backend"),
    ("train", ["checkpoint_every_min=0"], "checkpoint_every_min=0"),
    ("train", ["checkpoint_every_min=-1"], "checkpoint_every_min=-1"),
    ("train", ["model.alpha=inf"], "model.alpha=inf"),
    ("train", ["player.sha256=abcdef"], "64 hex digits"),
    # A folder where a file belongs says so (not "no such file"); a checkpoint given as a player
    # says what it is and where it goes, in one short line.
    ("train", ["player=file", "player.path={dir}"], "is a folder, not a file"),
    ("train", ["ckpt_path={dir}"], "is a folder, not a file"),
    ("evaluate", ["checkpoints=[{dir}]"], "is a folder, not a file"),
    ("synthesize", ["ckpt={dir}"], "is a folder, not a file"),
    # The shipped imitator is MsPacman's: another game's embedded says which ones ship.
    ("synthesize", ["ckpt=embedded"], "no imitator for Breakout ships with the package; shipped: game=MsPacman"),
    ("evaluate", ["checkpoints=[embedded:cnn]", "game=MsPacman"], "no imitator for MsPacman of model cnn"),
    ("train", ["player=file", "player.path={ckpt}"], "is a PyTorch checkpoint"),
    # A path the system refuses names the setting it came from.
    ("generate", ["paths.cache_dir=/proc/no-such-cache"], "(from paths.cache_dir=/proc/no-such-cache)"),
    # identify checks every clone's training config before the first clone trains.
    ("identify", ["data.protocol.trajectories=6"], "trajectories"),
    ("identify", ["players=[random,embedded]", "model.lr=-1"], "model.lr=-1"),
    ("player", ["steps=0"], "steps=0"),
    ("player", ["ppo.learning_rate=0"], "ppo.learning_rate=0"),
    ("player", ["precision=fp8"], "precision='fp8'"),
    ("player", ["stop_at=150000"], "stop_at=150000"),
    ("player", ["device=tpu"], "device='tpu'"),
    ("player", ["subprocess_envs=maybe"], "subprocess_envs"),
    ("player", ["algo=sarsa"], "algo='sarsa'"),
    ("player", ["algo=qrdqn", "precision=bf16"], "precision=bf16 is invalid with algo=qrdqn"),
    ("player", ["algo=qrdqn", "qrdqn.buffer_size=0"], "qrdqn.buffer_size=0"),
    ("player", ["algo=dqn", "dqn.exploration_final_eps=2"], "dqn.exploration_final_eps=2"),
    # Only where torch sees no GPU (CI, laptops): there, asking for one is refused before any work.
    *([("player", ["device=cuda"], "device=cuda")] if not torch.cuda.is_available() else []),
]
_CONFIGS = {"train": "train", "generate": "generate", "evaluate": "evaluate", "synthesize": "synthesize",
            "player": "train_player", "identify": "identify"}


def _main(command: str):
    import importlib

    return importlib.import_module(f"bc_lightning.{command}").main


@pytest.mark.parametrize(("command", "overrides", "named"), CATALOGUE,
                         ids=[f"{c}:{' '.join(o)}" for c, o, _ in CATALOGUE])
def test_bad_input_is_one_line_exit_2(command, overrides, named, cnn_ckpt, a_file, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    overrides = [o.format(ckpt=cnn_ckpt, file=a_file, dir=tmp_path) for o in overrides]
    extra = [] if command == "player" else [f"paths.output_dir={tmp_path}", f"paths.cache_dir={tmp_path / 'cache'}"]
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose(_CONFIGS[command], overrides=[*extra, *overrides])
    with pytest.raises(SystemExit) as e:
        _main(command)(cfg)  # Hydra passes a given config straight to the task function
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert named in lines[0], (named, lines[0])
    assert len(lines[0]) <= 400, f"one short line, not {len(lines[0])} characters"
    assert not (tmp_path / "cache").exists(), "nothing was generated before the check"


def test_report_on_a_missing_folder(tmp_path, capsys):
    from bc_lightning.report import main

    with pytest.raises(SystemExit) as e:
        main([str(tmp_path / "nowhere")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "nowhere" in err and "Traceback" not in err


@pytest.mark.slow
def test_every_entry_point_exits_2_without_traceback(tmp_path):
    """One real subprocess per entry point, all at once, each in its own run folder (a refused start
    removes its folder, and that must never race another process's); HYDRA_FULL_ERROR=1 brings the
    traceback back. No refused command leaves a run folder or a cache behind."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    env.pop("HYDRA_FULL_ERROR", None)

    def run(k: str) -> list[str]:
        return ["hydra.run.dir=" + str(tmp_path / "runs" / k / "run"), f"paths.cache_dir={tmp_path / 'cache'}"]

    cases = {
        "train": (["-m", "bc_lightning.train", *run("train"), "data.verify=bogus"], "bogus", 2),
        "generate": (["-m", "bc_lightning.generate", *run("generate"), "data.protocol.trajectories=0"], "trajectories=0", 2),
        "evaluate": (["-m", "bc_lightning.evaluate", *run("evaluate")], "checkpoints=[]", 2),
        "synthesize": (["-m", "bc_lightning.synthesize", *run("synthesize")], "ckpt", 2),
        "player": (["-m", "bc_lightning.player", "hydra.run.dir=" + str(tmp_path / "runs" / "player" / "run"), "steps=0"],
                   "steps=0", 2),
        "report": (["-m", "bc_lightning.report", str(tmp_path / "nowhere")], "nowhere", 2),
        "identify": (["-m", "bc_lightning.identify", *run("identify"), f"players=[dataset:{tmp_path}/a,embedded]"],
                     "manifest.json does not exist", 2),
        "export": (["-m", "bc_lightning.export", *run("export"), "minari.dataset_id=bad"], "minari.dataset_id='bad'", 2),
        "import_atari_head": (["-m", "bc_lightning.import_atari_head", str(tmp_path / "nowhere"), *run("import")],
                              "no such folder", 2),
        "train_minari": (["-m", "bc_lightning.train", *run("train_minari"), "data.source=minari",
                          f"data.minari_id={tmp_path}/none"], "data.minari_id=/path/to/<dataset>", 2),
        # Hydra's own refusal of an unknown key, worded as ours (cli_preflight), with the close name.
        "hydra_key": (["-m", "bc_lightning.train", *run("hydra_key"), "data.batchsize=3"], "did you mean data.batch_size?", 2),
    }
    procs = {k: subprocess.Popen([sys.executable, *a], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True) for k, (a, _, _) in cases.items()}
    full = subprocess.Popen([sys.executable, "-m", "bc_lightning.train", *run("full"), "data.verify=bogus"], cwd=tmp_path,
                            env={**env, "HYDRA_FULL_ERROR": "1"}, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    for k, p in procs.items():
        # Twelve interpreters start at once: generous, for a 2-core machine busy with other work.
        out, err = p.communicate(timeout=600)
        _, named, code = cases[k]
        assert p.returncode == code, (k, p.returncode, err)
        assert "Traceback" not in err + out, (k, err)
        assert named in err, (k, err)
        assert not (tmp_path / "runs" / k / "run").exists(), f"{k} left its run folder behind"
    _, err = full.communicate(timeout=600)
    assert full.returncode != 0 and "Traceback" in err and "ConfigError" in err
    assert not (tmp_path / "cache").exists()
    assert not (tmp_path / "outputs").exists()


@pytest.mark.slow
def test_ctrl_c_exits_quietly(tmp_path):
    """SIGINT in the middle of generation (workers running): exit 130, no traceback from anyone."""
    import signal
    import time

    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    env.pop("HYDRA_FULL_ERROR", None)
    p = subprocess.Popen([sys.executable, "-m", "bc_lightning.generate", f"hydra.run.dir={tmp_path / 'run'}",
                          f"paths.cache_dir={tmp_path / 'cache'}", "data.protocol.trajectories=300", "data.workers=2",
                          "data.n_envs=4"], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True,
                         # As a shell starts it: SIGINT at its default, whatever the test process inherited
                         # (a parent that ignores SIGINT passes that on, and Python then never raises Ctrl-C).
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    # Interrupt once the first trajectory is committed, so generation and its workers are running.
    # Any committed trajectory will do (they commit out of order); 300 of them cannot all be done by then.
    while time.time() < deadline and not list((tmp_path / "cache").rglob("trajectories/*.json")):
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGINT)  # like Ctrl-C in a terminal: the whole process group
    out, err = p.communicate(timeout=240)  # a loaded 2-core machine is slow to wind the workers down
    assert p.returncode == 130, err
    assert "Traceback" not in err + out, err
    assert "BrokenPipeError" not in err


def test_full_disk_and_unwritable_folder_are_one_line(capsys, monkeypatch):
    """OSErrors of storage (no space, read-only, no permission) name the file and the fix."""
    import errno

    from bc_lightning.cli_errors import cli_errors

    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    for code, text in ((errno.ENOSPC, "No space left on device"), (errno.EROFS, "Read-only file system")):
        with pytest.raises(SystemExit) as e, cli_errors():
            raise OSError(code, text, "/data/cache/datasets/x/trajectories/00001.frames.npy.tmp")
        err = capsys.readouterr().err
        assert e.value.code == 2 and text in err and "00001.frames.npy.tmp" in err and "data.cache_root" in err
    # A bug is not an expected error: its traceback stays.
    with pytest.raises(ZeroDivisionError), cli_errors():
        1 / 0


def test_resuming_a_run_folder_of_another_model_is_refused(cnn_ckpt, tmp_path, capsys, monkeypatch):
    """ckpt_path=last in a run folder whose last.ckpt is a CNN, with model=combined: refused up front."""
    import shutil

    from bc_lightning.train import main

    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    (tmp_path / "checkpoints").mkdir()
    shutil.copy(cnn_ckpt, tmp_path / "checkpoints" / "last.ckpt")
    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=[f"paths.output_dir={tmp_path}", f"paths.cache_dir={tmp_path / 'cache'}",
                                          "model=combined", "ckpt_path=last"])
    with pytest.raises(SystemExit) as e:
        main(cfg)
    err = capsys.readouterr().err
    assert e.value.code == 2 and "ckpt_path=last" in err and "cnn checkpoint" in err and "model=cnn" in err


def _write_a_file(tmp_path) -> str:
    f = tmp_path / "a_file"
    f.write_text("x")
    return str(f)


# Errors that Hydra itself raises, before any task function runs: only a real command line shows them.
HYDRA_CATALOGUE = [
    ("train", ["game=breakout"], "did you mean Breakout?"),
    ("train", ["model=combo"], "did you mean combined?"),
    ("generate", ["data.protocol.stickyp=0.1"], "did you mean data.protocol.sticky_p?"),
    # Each case starts a Python process (about 8 s on 2 cores): the rest run in the slow tier.
    pytest.param("evaluate", ["model.lr=1,2"], "--multirun", marks=pytest.mark.slow),
    pytest.param("train", ["model.lr=[1"], "cannot read the override", marks=pytest.mark.slow),
    pytest.param("train", ["hydra.run.dir={file}"], "is a file, not a folder", marks=pytest.mark.slow),
    pytest.param("generate", ["hydra.run.dir={file}/sub"], "cannot be created", marks=pytest.mark.slow),
]


def _catalogue_id(case) -> str:
    command, overrides, _ = case.values if hasattr(case, "values") else case
    return f"{command}:{' '.join(overrides)}"


@pytest.mark.parametrize(("command", "overrides", "named"), HYDRA_CATALOGUE,
                         ids=[_catalogue_id(c) for c in HYDRA_CATALOGUE])
def test_hydra_command_line_errors_are_one_line_exit_2(command, overrides, named, tmp_path):
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    args = [o.format(file=_write_a_file(tmp_path)) for o in overrides]
    r = subprocess.run([sys.executable, "-m", f"bc_lightning.{command}", *args], capture_output=True, text=True,
                       cwd=tmp_path, env=env, timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and lines[0].startswith("error: ") and named in lines[0], r.stderr
    assert "+" not in lines[0].split("error: ", 1)[1].split()[0], "no advice to add a misspelled key with +"
    assert not (tmp_path / "outputs").exists(), "no run folder was made"


def test_sweep_values_of_a_multirun_config_are_left_to_hydra():
    """hparams_search=... makes the run a multirun: a comma list on its command line is a sweep, not an error."""
    from bc_lightning.cli_preflight import CommandLineError, preflight

    preflight("train", ["hparams_search=mspacman_cnn", "model.lr=0.001,0.01"], "train")
    with pytest.raises(CommandLineError, match="--multirun"):
        preflight("train", ["model.lr=0.001,0.01"], "train")


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (Path(conf_dir()) / group).glob("*.yaml"))


#: Every option of every group a user swaps, composed into the command that takes it: the schema
#: must accept what the project ships (the optuna sweep needs its plugin, not installed here).
SHIPPED = ([("train", [f"experiment={o}"]) for o in _options("experiment")]
           + [("train", [f"debug={o}"]) for o in _options("debug")]
           + [("train", [f"hparams_search={o}"]) for o in _options("hparams_search") if "optuna" not in o]
           + [("train", [f"trainer={o}"]) for o in _options("trainer")]
           + [("train", [f"model={o}"]) for o in _options("model")]
           + [("train", [f"player={o}", *(["player.path=README.md"] if o == "file" else [])]) for o in _options("player")]
           + [("train", [f"logger={o}"]) for o in _options("logger")]
           + [("train", [f"callbacks={o}"]) for o in _options("callbacks")]
           + [("train", [f"launcher={o}"]) for o in _options("launcher") if o != "slurm"]
           + [("train", [f"game={g}", "budget=cpu"]) for g in _options("game")]
           + [("train", ["budget=sweep_cpu"]), ("train", ["game=Pong", "model=cnn"]),
              ("train", ["player.policy=sample", "player.temperature=0.5"]),
              ("generate", ["player.policy=epsilon"]), ("identify", []), ("identify", ["experiment=quick"]),
              ("evaluate", []), ("synthesize", ["ckpt=embedded"]), ("generate", [])])


def _tiered_shipped() -> list:
    """The default tier composes the first option of each group and the cases after the groups;
    the rest run in the slow tier."""
    seen: set[str] = set()
    out = []
    for command, overrides in SHIPPED:
        group = overrides[0].split("=")[0] if overrides else command
        slow = group in seen and group in ("experiment", "debug", "hparams_search", "trainer", "model", "player",
                                           "logger", "callbacks", "launcher", "game")
        seen.add(group)
        out.append(pytest.param(command, overrides, id=f"{command}:{' '.join(overrides)}",
                                marks=pytest.mark.slow if slow else ()))
    return out


@pytest.mark.parametrize(("command", "overrides"), _tiered_shipped())
def test_every_shipped_option_fits_the_schema(command, overrides, tmp_path):
    from bc_lightning.config_schema import validate

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose(_CONFIGS.get(command, command), overrides=[f"paths.output_dir={tmp_path}", *overrides])
    validate(cfg, _CONFIGS.get(command, command))


def test_a_schema_is_registered_in_hydras_config_store_per_command():
    from hydra.core.config_store import ConfigStore

    from bc_lightning.config_schema import SCHEMAS

    stored = ConfigStore.instance().list("")
    assert {f"{c}_schema.yaml" for c in SCHEMAS} <= set(stored)


@pytest.mark.parametrize("command", ["generate", "evaluate"])
@pytest.mark.parametrize("preset", ["experiment=quick", "budget=cpu", "experiment=table3_cpu"])
def test_the_shared_presets_fit_every_command(command, preset, tmp_path):
    """experiment= and budget= set training keys too; a command that does not train accepts them."""
    from bc_lightning.config_schema import validate

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose(command, overrides=[f"paths.output_dir={tmp_path}", preset])
    validate(cfg, command)
