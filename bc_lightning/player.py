"""``python -m bc_lightning.player game=Breakout``: train a player with PPO, write its zip and card.

``evaluate_only=true`` re-scores the zip in ``out_dir`` and prints the card's numbers.
"""

from __future__ import annotations

import json

import hydra
from omegaconf import DictConfig

from bc_lightning import conf_dir
from bc_lightning.cli_errors import cli_errors, run_cli
from bc_lightning.config_checks import check_player_training
from bc_lightning.console import quiet_console


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="train_player")
def main(cfg: DictConfig) -> dict:
    quiet_console()
    from bc_lightning.players.ppo_training import train_player

    with cli_errors(cfg):
        check_player_training(cfg)
        card = train_player(cfg)
    print(json.dumps({k: v for k, v in card.items() if k != "scores"}, indent=2))
    return card


if __name__ == "__main__":
    run_cli(main, "train_player")
