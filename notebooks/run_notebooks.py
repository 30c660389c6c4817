"""Run the notebooks, each into a copy with its outputs (the committed ones stay without):

    pip install -e ".[notebooks]"
    python notebooks/run_notebooks.py                       # all four, into outputs/notebooks/
    python notebooks/run_notebooks.py 03_results.ipynb      # one

What they read (environment variables, each with a default):
    BC_CACHE     the cache (default ~/.cache/bc_lightning)                    01
    BC_DATASET   a dataset folder (01: default the newest in the cache)        01, 02
    BC_CKPT      a Combined VAE checkpoint, trained on BC_DATASET (02: default the shipped MsPacman one, no dataset needed)   02
    BC_RESULTS   a results folder (default results/), BC_FIG3 its fig3.csv    03
    BC_IDENTIFY  an identify run folder (default the newest, else results/identify_breakout)   04
A notebook whose input is missing says so in its first code cell, and this exits non-zero.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    ap = argparse.ArgumentParser(prog="python notebooks/run_notebooks.py", description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="notebooks to run (default: all)")
    ap.add_argument("--out", type=Path, default=HERE.parent / "outputs" / "notebooks", help="where the copies go")
    args = ap.parse_args(argv)
    names = args.names or sorted(p.name for p in HERE.glob("*.ipynb"))
    args.out.mkdir(parents=True, exist_ok=True)
    failed = []
    for name in names:
        book = nbformat.read(HERE / name, as_version=4)
        try:
            NotebookClient(book, timeout=600, kernel_name="python3",
                           resources={"metadata": {"path": str(HERE.parent)}}).execute()
            print(f"ran {name}: {args.out / name}")
        except CellExecutionError as e:
            last = [ln for ln in str(e).strip().splitlines() if ln.strip()][-1]
            print(f"failed {name}: {last}", file=sys.stderr)
            failed.append(name)
        nbformat.write(book, args.out / name)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
