"""``python -m bc_lightning.identify game=Breakout players=[embedded,random,file:a.zip]``: who is playing?

Trains one clone per player, identifies held-out trajectories by the clones' likelihoods (against
the number of steps observed), and measures cross-imitation; see
:mod:`bc_lightning.identification.pipeline`. Writes ``identify.json``, ``identify.md``,
``accuracy.csv`` and the PNGs into the run folder.
"""

from __future__ import annotations

import logging

import hydra
from omegaconf import DictConfig

from bc_lightning import conf_dir
from bc_lightning.cli_errors import cli_errors, run_cli
from bc_lightning.console import quiet_console

log = logging.getLogger(__name__)


def identify(cfg: DictConfig) -> dict:
    from bc_lightning.identification.pipeline import run_identification

    return run_identification(cfg)


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="identify")
def main(cfg: DictConfig) -> None:
    quiet_console()  # one copy of each Lightning line, no adverts, for every clone it trains
    with cli_errors(cfg):  # a bad roster, player, seed or clone config: one line, exit 2, before any training
        res = identify(cfg)
    acc = res["accuracy"]
    print(f"{res['game']}, K = {res['K']} ({', '.join(p['name'] for p in res['players'])}), "
          f"{res['heldout']['trajectories']} held-out trajectories; chance {100 * res['chance']:.1f}%")
    for m in ("clone_selected", "clone_taken", "unigram_selected"):
        print(f"  {m:>17}: " + "  ".join(f"{n}:{100 * acc[m][str(n)]:.0f}%" for n in res["lengths"]))


if __name__ == "__main__":
    run_cli(main, "identify")
