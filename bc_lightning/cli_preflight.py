"""Hydra's own command-line errors as the project's one line, before Hydra starts the run.

Hydra reports a bad override (an unknown game or model, a misspelled key, a malformed value) in
several lines, with exit code 1, and a misspelled key gets the advice to add it with ``+``, which
is wrong for a typo. A run folder that is a file, or that cannot be created, fails inside Hydra
with a traceback. :func:`preflight` composes the command's config from its overrides as Hydra
is about to, turns each of those failures into a :class:`CommandLineError` (one ``error: ...``
line, exit 2, from ``cli_errors.cli_errors``) with a "did you mean" where there is a close name, and checks an
explicit ``hydra.run.dir`` / ``hydra.sweep.dir``. A multirun's sweep values, ``--help`` and
Hydra's other flags are left to Hydra.
"""

from __future__ import annotations

import difflib
import os
from pathlib import Path

from omegaconf import DictConfig


class CommandLineError(ValueError):
    """An override Hydra would refuse, or a run folder it cannot use: one line, exit 2."""


def _did_you_mean(word: str, choices: list[str], prefix: str = "") -> str:
    """`` (did you mean <prefix>X?)`` for the closest of ``choices`` (case first), else ``""``."""
    same_case = [c for c in choices if c.lower() == word.lower()]
    close = same_case or difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f" (did you mean {prefix}{close[0]}?)" if close else ""


def _unknown_option(exc, overrides: list[str]) -> CommandLineError:
    """``game=breakout``: the group's options, and the closest one."""
    group, _, option = str(getattr(exc, "missing_cfg_file", "") or "").rpartition("/")
    options = sorted(getattr(exc, "options", None) or [])
    given = next((o for o in overrides if o.lstrip("+~").split("=", 1)[0] == group), f"{group}={option}")
    return CommandLineError(f"{given} is not an option of {group}{_did_you_mean(option, options)}; choose from "
                       f"{', '.join(options)}.")


def _unknown_key(key: str, cfg: DictConfig | None, command: str) -> CommandLineError:
    """``data.protocl.sticky_p=0.1``: the first part of the key that does not exist, and its closest sibling."""
    parts = key.split(".")
    node, known = cfg, []
    for part in parts:
        if not isinstance(node, DictConfig) or part not in node.keys():
            siblings = [str(k) for k in node.keys()] if isinstance(node, DictConfig) else []
            bad = ".".join([*known, part])
            hint = _did_you_mean(part, siblings, "".join(f"{k}." for k in known))
            return CommandLineError(f"{key} is not a key of the config: {bad} does not exist{hint}. Check its "
                                    f"spelling (python -m bc_lightning.{command} --cfg job prints every key).")
        known.append(part)
        node = node[part]
    return CommandLineError(f"{key} cannot be overridden here. Check its spelling.")


def _base_config(config_name: str) -> DictConfig | None:
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir

    try:
        with initialize_config_dir(str(conf_dir()), version_base="1.3"):
            return compose(config_name)
    except Exception:  # noqa: BLE001 - only used for suggestions
        return None


def _sweeps(config_name: str, argv: list[str]) -> bool:
    """Whether the command line, without its sweep values, makes a multirun (``hydra.mode``)."""
    from hydra import compose, initialize_config_dir

    from bc_lightning import conf_dir

    plain = [a for a in argv if "," not in a.partition("=")[2]]
    try:
        with initialize_config_dir(str(conf_dir()), version_base="1.3"):
            cfg = compose(config_name, overrides=plain, return_hydra_config=True)
    except Exception:  # noqa: BLE001 - another error: the sweep question does not arise
        return False
    return str(cfg.hydra.get("mode")) == "RunMode.MULTIRUN"


def check_run_dir(key: str, value: str) -> None:
    """``hydra.run.dir`` / ``hydra.sweep.dir``: a folder, or one that can be created and written."""
    p = Path(value).expanduser()
    if p.exists() and not p.is_dir():
        raise CommandLineError(f"{key}={value} is a file, not a folder. Give a folder path.")
    parent = p
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise CommandLineError(f"{key}={value} cannot be created: {parent} is a file, not a folder. Give a folder path.")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CommandLineError(f"{key}={value} cannot be written: {parent} is read-only. Give a writable folder.")


def preflight(config_name: str, argv: list[str], command: str) -> None:
    """Raise CommandLineError for an override Hydra would refuse, or for an unusable run folder.

    ``argv``: the command line after the command (``sys.argv[1:]``); ``command``: its name, for the advice."""
    if any(a.startswith("-") for a in argv):  # --multirun, --help, --cfg, ...: Hydra's own handling
        return
    from hydra import compose, initialize_config_dir
    from hydra.errors import ConfigCompositionException, MissingConfigException, OverrideParseException

    from bc_lightning import conf_dir

    for a in argv:
        key, _, value = a.partition("=")
        if key in ("hydra.run.dir", "hydra.sweep.dir") and value:
            check_run_dir(key, value)
    try:
        with initialize_config_dir(str(conf_dir()), version_base="1.3"):
            compose(config_name, overrides=list(argv))
    except MissingConfigException as e:
        raise _unknown_option(e, argv) from None
    except OverrideParseException as e:
        raise CommandLineError(f"cannot read the override: {str(e).splitlines()[0]}. "
                               f"See python -m bc_lightning.{command} --help.") from None
    except ConfigCompositionException as e:
        cause = e.__cause__
        key = getattr(cause, "full_key", None)
        if key and "not in struct" in str(cause) or type(cause).__name__ == "ConfigKeyError":
            raise _unknown_key(str(key), _base_config(config_name), command) from None
        first = str(e).splitlines()[0].rstrip(".")
        if first.startswith("Ambiguous value") and _sweeps(config_name, argv):
            return  # a sweep value in a config that is a multirun (hparams_search=...): Hydra's to expand
        if first.startswith("Ambiguous value"):
            raise CommandLineError(f"{first}: write key=[a,b] for a list, quote it for a string, or add "
                                   "--multirun to sweep over it.") from None
        raise CommandLineError(f"{first}.") from None

