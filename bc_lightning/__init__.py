"""bc_lightning: behavioral cloning of Atari players (Combined VAE/Predictor, CNN, Separate VAE)."""

from pathlib import Path

__version__ = "0.1.0"


def conf_dir() -> Path:
    """The top-level ``conf/`` folder that sits beside the package in the source tree.

    Found from this file's location, so no environment variable is needed.
    """
    path = Path(__file__).resolve().parent.parent / "conf"
    if not (path / "train.yaml").is_file():
        raise FileNotFoundError(
            f"bc_lightning's Hydra configs were not found at {path}. Install the project from its "
            "source tree with `pip install -e .` so that conf/ stays beside bc_lightning/."
        )
    return path
