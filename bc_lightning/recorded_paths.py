"""Paths inside the JSON files a run writes (``results.json``, ``identify.json``), machine-free.

A results file is shared, committed and moved: an absolute path such as
``/home/alice/bc/outputs/Pong/combined/checkpoints/best-epoch08.ckpt`` names one machine and
breaks once the folder is copied. So every path a results file records is written as

- ``bc_lightning/...`` for a file inside the installed package (the embedded players);
- relative to the folder holding the results file (``checkpoints/best-epoch08.ckpt``,
  ``../combined/checkpoints/last.ckpt``), when the path lies below the working directory or
  below that folder, as a project's ``outputs/``, ``players_out/`` and ``multirun/`` do;
- ``~/...`` for a path below the home folder (the dataset cache);
- absolute otherwise (a path the user chose elsewhere, e.g. ``/scratch``): it cannot be shortened.

:func:`resolve_recorded_path` turns a recorded value back into a path. In memory (what
``train(cfg)`` returns, what the pipeline hands on) paths stay absolute; only the files are
machine-free.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

#: The installed package's folder; its files are recorded from the package's name.
PACKAGE_DIR = Path(__file__).resolve().parent


def _under(p: Path, root: Path) -> bool:
    return p == root or root in p.parents


def portable_path(path: str | os.PathLike, base_dir: str | os.PathLike) -> str:
    """``path`` as a results file in ``base_dir`` records it (the rules in the module docstring)."""
    p = Path(os.path.abspath(Path(path).expanduser()))
    base = Path(os.path.abspath(base_dir))
    if _under(p, PACKAGE_DIR):
        return (PACKAGE_DIR.name / p.relative_to(PACKAGE_DIR)).as_posix()
    cwd = Path.cwd()
    if _under(p, base) or (_under(p, cwd) and _under(base, cwd)):
        return Path(os.path.relpath(p, base)).as_posix()
    home = Path.home()
    if _under(p, home) and p != home:
        return "~/" + p.relative_to(home).as_posix()
    return p.as_posix()


def resolve_recorded_path(value: str, base_dir: str | os.PathLike) -> str:
    """The path a results file in ``base_dir`` means by ``value`` (absolute, normalized)."""
    if value.startswith("~"):
        return os.path.normpath(os.path.expanduser(value))
    if os.path.isabs(value):
        return os.path.normpath(value)
    if value.split("/", 1)[0] == PACKAGE_DIR.name:
        return os.path.normpath(PACKAGE_DIR.parent / value)
    return os.path.normpath(Path(os.path.abspath(base_dir)) / value)


def portable_record(obj: Any, base_dir: str | os.PathLike) -> Any:
    """A copy of a JSON-able record with every absolute path string made :func:`portable_path`.

    Only strings that are absolute paths change: labels, names and reasons are never absolute."""
    if isinstance(obj, dict):
        return {k: portable_record(v, base_dir) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [portable_record(v, base_dir) for v in obj]
    if isinstance(obj, str) and os.path.isabs(obj) and "\n" not in obj:
        return portable_path(obj, base_dir)
    return obj


def write_record_json(path: str | os.PathLike, record: dict, *, indent: int = 2) -> None:
    """Write ``record`` to ``path`` with portable paths, whole or not at all (temp file, then rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(portable_record(record, path.parent), indent=indent))
    tmp.replace(path)


def read_results_json(path: str | os.PathLike) -> dict:
    """A ``results.json`` with the paths a caller opens made absolute again: the checkpoints, the
    dataset folder, the player file and an evaluation's imitator checkpoints."""
    path = Path(path)
    res = json.loads(path.read_text())
    base = path.parent

    def fix(d: dict | None, key: str) -> None:
        if isinstance(d, dict) and isinstance(d.get(key), str):
            d[key] = resolve_recorded_path(d[key], base)

    for k in list((res.get("checkpoints") or {})):
        fix(res["checkpoints"], k)
    fix(res.get("dataset"), "dir")
    fix(res.get("player"), "file")
    for entry in (res.get("imitators") or {}).values():
        fix(entry, "checkpoint")
    return res
