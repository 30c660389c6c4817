"""The ``results.json`` format: one version number, written by every writer, checked by every reader.

``train``, ``evaluate`` and a sweep's failed point write ``results.json`` through
:func:`write_results_json`, which stamps :data:`RESULTS_FORMAT_VERSION`. The report reads only
files of this version: an older file (none is committed) is skipped with one line that says to
regenerate it, instead of being read back through compatibility guesses.

Version 1: evaluations record the weights they scored (``weights``: best, final or unknown) and,
with the player at the controls, the per-episode majority baseline (``majority_baseline``); every
label names the player and each departure from the paper's protocol, the precision included.
"""

from __future__ import annotations

import os

from bc_lightning.recorded_paths import write_record_json

RESULTS_FORMAT_VERSION = 1


def write_results_json(path: str | os.PathLike, record: dict) -> None:
    """Write a results record (whole or not at all, paths portable) with ``format_version`` first."""
    write_record_json(path, {"format_version": RESULTS_FORMAT_VERSION, **record})


def format_problem(record: dict) -> str | None:
    """Why a results record cannot be read by this version of the project, or None when it can."""
    v = record.get("format_version")
    if v == RESULTS_FORMAT_VERSION:
        return None
    found = "no format_version" if v is None else f"format_version {v!r}"
    return (f"{found}, but this bc_lightning reads format_version {RESULTS_FORMAT_VERSION}: "
            "regenerate it with this version (re-run its command in its folder)")
