"""Trajectory datasets: the protocol, the on-disk store, generation and the LightningDataModule."""
