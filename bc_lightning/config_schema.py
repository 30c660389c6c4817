"""The config schema: every command's settings as typed dataclasses, registered in Hydra's ConfigStore.

:func:`validate` checks a composed config against its command's schema before any expensive
work. The types, the choices (enums) and the set of keys come from here, so a misspelled key is
refused even when it was added with ``+`` (Hydra adds such keys without a word). A value's range
is checked by the dataclass that defines it (the rules by :class:`~bc_lightning.env_rules.EnvRules`,
a protocol by :class:`~bc_lightning.data.protocol.Protocol`, the play mode by
:class:`~bc_lightning.players.play_mode.PlayMode`, plain settings by their section's
``__post_init__``). A ``_target_`` node (a model, the player source, the trainer, a callback,
the logger) is checked against the signature of what it instantiates: its keys, its simple
types and, where the target defines ``check_kwargs``, its own ranges. Checks that relate several
settings stay in :mod:`bc_lightning.config_checks`.
"""

from __future__ import annotations

import difflib
import enum
import importlib
import inspect
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, MissingMandatoryValue, OmegaConfBaseException, ValidationError

from bc_lightning.data.minari_format import require_minari
from bc_lightning.data.protocol import Protocol
from bc_lightning.data.targets import Targets
from bc_lightning.env_rules import PAPER_RULES, EnvRules
from bc_lightning.cli_errors import ConfigError
from bc_lightning.field_checks import FieldValueError, require_float, require_int
from bc_lightning.games import GAMES, check_game

# OmegaConf reads the annotations at runtime: ``Optional[...]``, not ``X | None``, for Python 3.10.
# ruff: noqa: UP007, UP045


class Verify(enum.Enum):
    full = "full"
    size = "size"
    none = "none"


class EnvBackend(enum.Enum):
    """Which lockstep env steps the games: ``python`` (the factory's own) or ``ale_vector`` (ale-py's
    C++ threads, refused for a game where it is not exact). Both give the same bytes."""

    python = "python"
    ale_vector = "ale_vector"


class Source(enum.Enum):
    play = "play"          # the configured player plays the protocol here (Algorithm 1 scores the clone)
    dataset = "dataset"    # a dataset folder in the project's format (e.g. from import_atari_head)
    minari = "minari"      # a local Minari dataset, converted once into the project's format


class Driver(enum.Enum):
    player = "player"
    imitator = "imitator"


class Prior(enum.Enum):
    empirical = "empirical"
    standard = "standard"


class Mode(enum.Enum):
    max = "max"
    min = "min"


# --- the sections shared by the commands -----------------------------------------------------------

@dataclass
class PathsConfig:
    cache_dir: str = "~/.cache/bc_lightning"
    output_dir: Optional[str] = None


@dataclass
class GameConfig:
    name: str = "Breakout"
    n_actions: int = 4

    def __post_init__(self) -> None:
        game = check_game(self.name)
        if self.n_actions != GAMES[game]:
            raise FieldValueError("n_actions", self.n_actions, f"{GAMES[game]}, {game}'s minimal action set "
                                                               "(leave game.n_actions at its default)")


@dataclass
class RulesConfig:
    sticky_p: float = PAPER_RULES.sticky_p
    terminal_on_life_loss: bool = PAPER_RULES.terminal_on_life_loss
    max_steps: int = PAPER_RULES.max_steps

    def __post_init__(self) -> None:
        EnvRules(self.sticky_p, self.terminal_on_life_loss, self.max_steps)


@dataclass
class ProtocolConfig(RulesConfig):
    trajectories: int = 300
    conditions: list[list[int]] = field(default_factory=lambda: [[0, 4], [75, 1], [100, 1]])
    seed: int = 0

    def __post_init__(self) -> None:
        Protocol(self.trajectories, tuple(map(tuple, self.conditions)),
                 EnvRules(self.sticky_p, self.terminal_on_life_loss, self.max_steps), self.seed)


@dataclass
class ConditionConfig(ProtocolConfig):
    """An Algorithm-1 condition: a protocol of ``episodes`` episodes (its ``trajectories`` unused)."""

    name: str = MISSING
    episodes: int = 300

    def __post_init__(self) -> None:
        if not self.name:
            raise FieldValueError("name", self.name, "a condition name")
        require_int("episodes", self.episodes, 1, hint=" (the paper uses 300 episodes)")
        Protocol(self.episodes, tuple(map(tuple, self.conditions)),
                 EnvRules(self.sticky_p, self.terminal_on_life_loss, self.max_steps), self.seed)


@dataclass
class SplitConfig:
    val_fraction: float = 0.2
    seed: int = 0

    def __post_init__(self) -> None:
        require_float("val_fraction", self.val_fraction, 0.0, 1.0, lo_open=True, hi_open=True,
                      hint=" (the paper's 0.2)")
        require_int("seed", self.seed, 0)


@dataclass
class DataConfig:
    cache_root: str = "~/.cache/bc_lightning/datasets"
    n_envs: int = 16
    workers: int = 2
    env_backend: EnvBackend = EnvBackend.python
    verify: Verify = Verify.full
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    split: SplitConfig = field(default_factory=SplitConfig)
    train_trajectories: Optional[int] = None
    batch_size: int = 32
    num_workers: int = 0
    pin_memory: bool = False
    shuffle_seed: int = 0
    source: Source = Source.play
    minari_id: Optional[str] = None
    dataset_dir: Optional[str] = None
    targets: Targets = Targets.selected

    def __post_init__(self) -> None:
        if self.targets == Targets.distribution and self.source != Source.play:
            raise FieldValueError("targets", self.targets.value, "selected: recorded play "
                                  f"(data.source={self.source.value}) carries no player's distribution")
        if self.source == Source.minari and not self.minari_id:
            raise FieldValueError("minari_id", self.minari_id, "a local Minari dataset's id or folder with "
                                  "data.source=minari, e.g. data.minari_id=/path/to/<dataset>")
        if self.source == Source.minari:
            require_minari("data.source=minari")
        if self.source == Source.dataset and not self.dataset_dir:
            raise FieldValueError("dataset_dir", self.dataset_dir, "a dataset folder with data.source=dataset, "
                                  "e.g. data.dataset_dir=<cache>/datasets/atari_head/<Game>/<subject>-<digest>")
        if self.source == Source.dataset and not (Path(self.dataset_dir).expanduser() / "manifest.json").is_file():
            raise FieldValueError("dataset_dir", self.dataset_dir, "a folder holding a dataset's manifest.json "
                                  "(the output of import_atari_head, or of generate)")
        require_int("n_envs", self.n_envs, 1, hint=" (environments in lockstep)")
        require_int("workers", self.workers, 0, hint=" (0 steps the emulators in this process)")
        require_int("train_trajectories", self.train_trajectories, 1, none_ok=True)
        require_int("batch_size", self.batch_size, 1, hint=" (the paper's 32)")
        require_int("num_workers", self.num_workers, 0)
        require_int("shuffle_seed", self.shuffle_seed, 0)
        _require_folder("cache_root", self.cache_root)


def _require_folder(name: str, value: str) -> None:
    """A folder that exists or can be made: no file stands at it or above it. (A read-only one
    can still serve complete datasets; that is checked when a dataset opens.)"""
    if not value:
        raise FieldValueError(name, value, "a folder path")
    p = Path(value).expanduser()
    while not p.exists() and p != p.parent:
        p = p.parent
    if not p.is_dir():
        raise FieldValueError(name, value, f"a folder ({p} is a file)")


@dataclass
class EvalConfig:
    interpolatory: ConditionConfig = field(default_factory=lambda: ConditionConfig(name="interpolatory"))
    extrapolatory: ConditionConfig = field(default_factory=lambda: ConditionConfig(name="extrapolatory"))
    driver: Driver = Driver.player
    full_games: int = 10

    def __post_init__(self) -> None:
        require_int("full_games", self.full_games, 1)


# --- one schema per command ------------------------------------------------------------------------

@dataclass
class SharedPresetKeys:
    """Keys that the presets every command shares (``experiment=``, ``budget=``) set for training.
    A command that does not train accepts them and leaves them unread; ``train`` types them."""

    epochs: Any = None
    trainer: Any = None
    callbacks: Any = None
    eval: Any = None
    model: Any = None
    tags: Any = None
    run_tag: Any = None
    torch_threads: Any = None
    budget_name: Any = None
    skip_missing_player: Any = None
    optimized_metric: Any = None
    optimized_mode: Any = None
    sweep_name: Any = None
    debug_mode: Any = None


@dataclass
class GenerateConfig(SharedPresetKeys):
    paths: PathsConfig = field(default_factory=PathsConfig)
    game: GameConfig = field(default_factory=GameConfig)
    player: Any = None
    rules: RulesConfig = field(default_factory=RulesConfig)
    data: DataConfig = field(default_factory=DataConfig)
    trajectories: Optional[int] = None

    def __post_init__(self) -> None:
        require_int("trajectories", self.trajectories, 1, none_ok=True, hint=" (default: data.protocol.trajectories)")



class ExportFormat(enum.Enum):
    minari = "minari"


@dataclass
class MinariExportConfig:
    """``python -m bc_lightning.export``'s ``minari.*`` settings (conf/export.yaml says what each does)."""

    dataset_id: Optional[str] = None
    root: Optional[str] = None
    overwrite: bool = False
    author: str = "bc_lightning"
    author_email: Optional[str] = None
    code_permalink: Optional[str] = None

    def __post_init__(self) -> None:
        if self.root is not None:
            _require_folder("root", self.root)
        if not self.author:
            raise FieldValueError("author", self.author, "a name, which Minari records as the dataset's author")


@dataclass
class ExportConfig(GenerateConfig):
    format: ExportFormat = ExportFormat.minari
    minari: MinariExportConfig = field(default_factory=MinariExportConfig)


@dataclass
class AtariHeadSettings:
    """``import_atari_head``'s own settings (``atari_head.*``)."""

    folder: Optional[str] = None
    frames_per_step: int = 4
    subjects: Optional[list[str]] = None

    def __post_init__(self) -> None:
        # An unset folder is refused by the importer itself (the schema's defaults must build).
        require_int("frames_per_step", self.frames_per_step, 1, hint=" (the env factory's frame skip is 4)")


@dataclass
class ImportAtariHeadConfig:
    paths: PathsConfig = field(default_factory=PathsConfig)
    game: GameConfig = field(default_factory=GameConfig)
    rules: RulesConfig = field(default_factory=RulesConfig)
    data: DataConfig = field(default_factory=DataConfig)
    atari_head: AtariHeadSettings = field(default_factory=AtariHeadSettings)


@dataclass
class EvaluateConfig(GenerateConfig):
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoints: list[str] = field(default_factory=list)
    conditions: list[str] = field(default_factory=lambda: ["interpolatory", "extrapolatory"])
    n_envs: int = 16
    workers: int = 2
    env_backend: EnvBackend = EnvBackend.python
    force: bool = False

    def __post_init__(self) -> None:
        require_int("n_envs", self.n_envs, 1, hint=" (environments in lockstep)")
        require_int("workers", self.workers, 0, hint=" (0 steps the emulators in this process)")


@dataclass
class SynthesizeConfig(GenerateConfig):
    ckpt: str = MISSING
    samples: int = 1000
    prior: Prior = Prior.empirical
    top_k: int = 5
    max_encode: Optional[int] = 50_000
    traversal_steps: int = 7
    seed: int = 0

    def __post_init__(self) -> None:
        require_int("samples", self.samples, 1)
        require_int("top_k", self.top_k, 1)
        require_int("max_encode", self.max_encode, 2, none_ok=True)
        require_int("traversal_steps", self.traversal_steps, 2)
        require_int("seed", self.seed, 0)


@dataclass
class TrainConfig(GenerateConfig):
    model: Any = None
    trainer: Any = None
    callbacks: Optional[dict[str, Any]] = None
    logger: Any = None
    eval: EvalConfig = field(default_factory=EvalConfig)
    seed: int = 0
    epochs: int = 20
    ckpt_path: Optional[str] = None
    checkpoint_every_min: float = 10.0
    torch_threads: Optional[int] = None
    tags: list[str] = field(default_factory=list)
    run_tag: str = ""
    optimized_metric: str = "val/acc"
    optimized_mode: Mode = Mode.max
    skip_missing_player: bool = False
    budget_name: Optional[str] = None
    debug_mode: Optional[str] = None
    sweep_name: Optional[str] = None

    def __post_init__(self) -> None:
        require_int("seed", self.seed, 0)
        require_int("epochs", self.epochs, 1, hint=" (the paper's 20)")
        require_float("checkpoint_every_min", self.checkpoint_every_min, 0.0, lo_open=True,
                      hint=" (minutes between in-epoch saves of last.ckpt)")
        require_int("torch_threads", self.torch_threads, 1, none_ok=True)


@dataclass
class IdentifySettings:
    lengths: list[int] = field(default_factory=lambda: [1, 5, 10, 25, 50, 100])
    calibrate: bool = True
    cross_imitation: bool = True
    pooled_vae: bool = False
    pooled_epochs: Optional[int] = None
    n_envs: int = 16
    workers: int = 2
    env_backend: EnvBackend = EnvBackend.python
    force: bool = False
    pooled_model: Any = None

    def __post_init__(self) -> None:
        if not self.lengths or any(n < 1 for n in self.lengths):
            raise FieldValueError("lengths", list(self.lengths), "a non-empty list of step counts >= 1")
        require_int("pooled_epochs", self.pooled_epochs, 1, none_ok=True)
        require_int("n_envs", self.n_envs, 1)
        require_int("workers", self.workers, 0)


@dataclass
class IdentifyEvalConfig(EvalConfig):
    heldout: ConditionConfig = field(default_factory=lambda: ConditionConfig(name="heldout"))


@dataclass
class IdentifyConfig(TrainConfig):
    eval: IdentifyEvalConfig = field(default_factory=IdentifyEvalConfig)
    identify: IdentifySettings = field(default_factory=IdentifySettings)
    players: list[Any] = field(default_factory=list)


@dataclass
class PPOSettings:
    n_envs: int = 8
    n_steps: int = 128
    n_epochs: int = 4
    batch_size: int = 256
    learning_rate: float = 2.5e-4
    clip_range: float = 0.1
    vf_coef: float = 0.5
    ent_coef: float = 0.01

    def __post_init__(self) -> None:
        for name in ("n_envs", "n_steps", "n_epochs", "batch_size"):
            require_int(name, getattr(self, name), 1)
        for name in ("learning_rate", "clip_range"):
            require_float(name, getattr(self, name), 0.0, lo_open=True)
        for name in ("vf_coef", "ent_coef"):
            require_float(name, getattr(self, name), 0.0)


@dataclass
class ValueSettings:
    """DQN's and QR-DQN's settings (``qrdqn.*``, ``dqn.*``); each algorithm's YAML gives its own."""

    n_envs: int = 1
    learning_rate: float = 1e-4
    buffer_size: int = 100_000
    learning_starts: int = 100
    batch_size: int = 32
    gamma: float = 0.99
    train_freq: int = 4
    gradient_steps: int = 1
    target_update_interval: int = 1000
    exploration_steps: int = 1_000_000
    exploration_final_eps: float = 0.01
    optimize_memory_usage: bool = False
    refill_steps: Optional[int] = None
    n_quantiles: Optional[int] = None
    max_grad_norm: Optional[float] = None

    def __post_init__(self) -> None:
        for name in ("n_envs", "buffer_size", "batch_size", "train_freq", "gradient_steps",
                     "target_update_interval", "exploration_steps"):
            require_int(name, getattr(self, name), 1)
        require_int("learning_starts", self.learning_starts, 0)
        require_int("refill_steps", self.refill_steps, 0, none_ok=True)
        require_int("n_quantiles", self.n_quantiles, 1, none_ok=True)
        require_float("learning_rate", self.learning_rate, 0.0, lo_open=True)
        require_float("gamma", self.gamma, 0.0, hi=1.0)
        require_float("exploration_final_eps", self.exploration_final_eps, 0.0, hi=1.0)
        if self.max_grad_norm is not None:
            require_float("max_grad_norm", self.max_grad_norm, 0.0, lo_open=True)


class Algo(enum.Enum):
    ppo = "ppo"
    qrdqn = "qrdqn"
    dqn = "dqn"


class PlayerPrecision(enum.Enum):
    fp32 = "fp32"
    bf16 = "bf16"


class Device(enum.Enum):
    auto = "auto"
    cpu = "cpu"
    cuda = "cuda"


@dataclass
class TrainPlayerConfig:
    game: GameConfig = field(default_factory=GameConfig)
    algo: Algo = Algo.ppo
    steps: int = 1_000_000
    stop_at: Optional[int] = None
    seed: int = 0
    out_dir: str = "players_out"
    checkpoint_every: int = 100_000
    log_every: int = 20_000
    torch_threads: Optional[int] = None
    precision: PlayerPrecision = PlayerPrecision.fp32
    device: Device = Device.auto
    subprocess_envs: bool = False
    evaluate_only: bool = False
    evaluate_path: Optional[str] = None
    write_card: bool = False
    eval_episodes: int = 10
    eval_seed: int = 10_000
    ppo: PPOSettings = field(default_factory=PPOSettings)
    qrdqn: ValueSettings = field(default_factory=ValueSettings)
    dqn: ValueSettings = field(default_factory=ValueSettings)

    def __post_init__(self) -> None:
        for name in ("steps", "checkpoint_every", "log_every", "eval_episodes"):
            require_int(name, getattr(self, name), 1)
        require_int("seed", self.seed, 0)
        require_int("eval_seed", self.eval_seed, 0)
        require_int("torch_threads", self.torch_threads, 1, none_ok=True)
        require_int("stop_at", self.stop_at, 1, none_ok=True)


#: Each command's schema, by its config name (conf/<name>.yaml).
SCHEMAS: dict[str, type] = {
    "generate": GenerateConfig, "evaluate": EvaluateConfig, "synthesize": SynthesizeConfig,
    "train": TrainConfig, "identify": IdentifyConfig, "train_player": TrainPlayerConfig,
    "import_atari_head": ImportAtariHeadConfig, "export": ExportConfig,
}

for _name, _node in SCHEMAS.items():
    # In Hydra's ConfigStore, so an application built on ours can extend them (defaults: - train_schema).
    ConfigStore.instance().store(name=f"{_name}_schema", node=_node)


# --- validation ------------------------------------------------------------------------------------

def validate(cfg: DictConfig, command: str) -> None:
    """Check ``cfg`` against the schema of ``command``; a bad setting is a :class:`ConfigError`
    whose one line names the key as the user typed it."""
    try:
        plain = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False)
    except OmegaConfBaseException as e:
        raise ConfigError(_omegaconf_message(e)) from None
    plain.pop("hydra", None)
    schema = OmegaConf.structured(SCHEMAS[command])
    try:
        merged = OmegaConf.merge(schema, plain)
        _build(merged, "")
    except FieldValueError as e:
        raise ConfigError(e.message(getattr(e, "prefix", ""))) from None
    except OmegaConfBaseException as e:
        raise ConfigError(_omegaconf_message(e, SCHEMAS[command])) from None
    _check_targets(plain, "")
    if isinstance(plain.get("trainer"), dict):
        _check_trainer(plain["trainer"])


def _check_trainer(trainer: dict) -> None:
    """This project's limits on Lightning's Trainer settings (their types come from its signature):
    a batch limit of 0 would train or validate nothing, and the accelerator is one Lightning has."""
    from lightning.pytorch.accelerators import AcceleratorRegistry

    for key in ("limit_train_batches", "limit_val_batches"):
        v = trainer.get(key)
        if not (v is None or (isinstance(v, int) and not isinstance(v, bool) and v >= 1)
                or (isinstance(v, float) and 0.0 < v <= 1.0)):
            raise ConfigError(FieldValueError(key, v, "a batch count >= 1, a fraction in (0, 1], or null for all "
                                                      "batches").message("trainer."))
    fdr = trainer.get("fast_dev_run", False)
    if not (isinstance(fdr, bool) or (isinstance(fdr, int) and fdr >= 0)):
        raise ConfigError(FieldValueError("fast_dev_run", fdr, "true, false or a batch count >= 1").message("trainer."))
    try:
        require_int("max_epochs", trainer.get("max_epochs", 1), 1, hint=" (the paper's 20)")
        require_int("log_every_n_steps", trainer.get("log_every_n_steps"), 1, none_ok=True)
    except FieldValueError as e:
        raise ConfigError(e.message("trainer.")) from None
    accelerators = ("auto", "gpu", *sorted(AcceleratorRegistry.available_accelerators()))
    acc = trainer.get("accelerator", "auto")
    if isinstance(acc, str) and acc not in accelerators:
        raise ConfigError(f"trainer.accelerator={acc!r} is invalid: choose one of {', '.join(accelerators)}.")


def _build(node: DictConfig, prefix: str) -> None:
    """Instantiate the schema's dataclasses, innermost first, so each ``__post_init__`` runs and
    an error is named at its own path."""
    # ``rules`` first: the protocol and the conditions interpolate it, and an error must name the
    # key the user typed (rules.sticky_p), not the first place that reads it.
    for key in sorted(node, key=lambda k: k != "rules"):
        child = node._get_node(key)
        if isinstance(child, DictConfig) and OmegaConf.get_type(child) not in (dict, None):
            _build(child, f"{prefix}{key}.")
    if OmegaConf.get_type(node) in (dict, None):
        return
    try:
        OmegaConf.to_object(node)
    except FieldValueError as e:
        if not hasattr(e, "prefix"):
            e.prefix = prefix
        raise


def _omegaconf_message(e: OmegaConfBaseException, schema: type | None = None) -> str:
    """OmegaConf's validation error as one line naming the key (``schema``: the command's, for
    the keys a misspelled one could have meant)."""
    key = getattr(e, "full_key", None) or ""
    if isinstance(e, MissingMandatoryValue):
        return f"{key} is required: pass {key}=<value> on the command line."
    if isinstance(e, ConfigKeyError) and key:
        parent, _, leaf = key.rpartition(".")
        known = _schema_keys(schema, parent)
        return _unknown_key(key, f"{parent + '.' if parent else ''}", known, "this command")
    msg = str(getattr(e, "msg", e)).splitlines()[0]
    if isinstance(e, ValidationError) and key:
        return f"{key}={getattr(e, 'value', '?')!r} is invalid: {msg}"
    return f"{key + ': ' if key else ''}{msg}"


def _schema_keys(schema: type | None, path: str) -> list[str]:
    """The keys ``schema`` allows at ``path``."""
    node: Any = schema
    for part in filter(None, path.split(".")):
        node = typing.get_type_hints(node).get(part) if inspect.isclass(node) else None
    return list(typing.get_type_hints(node)) if inspect.isclass(node) else []


# --- _target_ nodes --------------------------------------------------------------------------------

def _unknown_key(key: str, prefix: str, known: list[str], owner: str) -> str:
    """One line for a key the schema does not have: the nearest name, else the names there are."""
    leaf = key.rpartition(".")[2]
    near = difflib.get_close_matches(leaf, known, n=1)
    if near:
        fix = f"did you mean {prefix}{near[0]}?"
    elif len(known) <= 12:
        fix = f"{prefix.rstrip('.') or 'the top level'} has {', '.join(known)}."
    else:
        fix = "remove it."
    return f"{key} is not a setting of {owner} (a key added with + must be one too): {fix}"


_HYDRA_KEYS = {"_target_", "_partial_", "_recursive_", "_convert_", "_args_"}


def target_callable(path: str):
    """The class or function a ``_target_`` names; a ConfigError when it cannot be imported."""
    module, _, name = str(path).rpartition(".")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError, ValueError) as e:
        raise ConfigError(f"_target_={path!r} cannot be imported ({type(e).__name__}: {e}). Use one of the "
                          "config group's options, or an importable class.") from None


def _check_targets(node: Any, prefix: str) -> None:
    """Every ``_target_`` node below ``node``: its keys and simple types against the target's signature."""
    if isinstance(node, list):
        for i, v in enumerate(node):
            _check_targets(v, f"{prefix}{i}.")
        return
    if not isinstance(node, dict):
        return
    if "_target_" in node:
        _check_target_node(node, prefix)
    for k, v in node.items():
        if k != "_target_":
            _check_targets(v, f"{prefix}{k}.")


def _check_target_node(node: dict, prefix: str) -> None:
    fn = target_callable(node["_target_"])
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):  # a builtin without a signature (datetime.timedelta): its own checks
        return
    params = {n: p for n, p in sig.parameters.items() if n != "self"}
    open_kwargs = any(p.kind is p.VAR_KEYWORD for p in params.values())
    try:
        hints = typing.get_type_hints(fn.__init__ if inspect.isclass(fn) else fn)
    except Exception:  # noqa: BLE001 - annotations that do not resolve: keys are still checked
        hints = {}
    for key, value in node.items():
        if key in _HYDRA_KEYS:
            continue
        if key not in params:
            if open_kwargs:
                continue
            raise ConfigError(_unknown_key(f"{prefix}{key}", prefix, list(params), node["_target_"]))
        if key in hints and not _fits(value, hints[key]):
            raise ConfigError(f"{prefix}{key}={value!r} is invalid: {node['_target_'].rsplit('.', 1)[-1]} takes "
                              f"{_type_name(hints[key])}.")
    check = getattr(fn, "check_kwargs", None)
    if check is not None:
        kwargs = {k: v for k, v in node.items() if k not in _HYDRA_KEYS}
        try:
            check(**kwargs)
        except FieldValueError as e:
            raise ConfigError(e.message(prefix)) from None
        except ValueError as e:  # a domain dataclass's own message, which names its key
            raise ConfigError(str(e)) from None


def _fits(value: Any, hint: Any) -> bool:
    """Whether ``value`` (plain, from the resolved config) fits a simple annotation; anything the
    check does not understand passes (the target checks it when it runs)."""
    origin = typing.get_origin(hint)
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        return any(_fits(value, h) for h in typing.get_args(hint))
    if origin is typing.Literal:
        return value in typing.get_args(hint)
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    return True if origin is None or not isinstance(origin, type) else isinstance(value, origin)


def _type_name(hint: Any) -> str:
    """``one of 32-true, bf16-mixed, ...`` for literals (a union's flattened), else the types' names."""
    literals, others = [], []

    def walk(h: Any) -> None:
        origin = typing.get_origin(h)
        if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
            for a in typing.get_args(h):
                walk(a)
        elif origin is typing.Literal:
            literals.extend(a for a in typing.get_args(h) if a not in literals)
        else:
            others.append("null" if h is type(None) else getattr(h, "__name__", str(h)))

    walk(hint)
    parts = ([f"one of {', '.join(map(str, literals))}"] if literals else []) + others
    return " or ".join(parts)
