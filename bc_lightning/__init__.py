"""bc_lightning: behavioral cloning of Atari players (Combined VAE/Predictor, CNN, Separate VAE)."""

from pathlib import Path

__version__ = "0.1.0"


def conf_dir() -> Path:
    """The Hydra configs: ``bc_lightning/conf``, a link to the top-level ``conf/`` in the source
    tree and a copy of it in an installed wheel. Found from this file's location."""
    path = Path(__file__).resolve().parent / "conf"
    if not (path / "train.yaml").is_file():
        raise FileNotFoundError(
            f"bc_lightning's Hydra configs were not found at {path}: reinstall the project "
            "(pip install . or pip install -e . from its source tree)."
        )
    return path
