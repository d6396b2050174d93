"""One table of several grids that differ in their configuration only (the authors' options one at a time): per grid
and method, the final return with mean and with sampled actions (mean ± sd over seeds) and the distance to the goal,
from each grid's ``summary.csv``, with the difference to the ``paper`` grid's.

    python benchmarks/options_table.py docs/benchmarks/antpos_authors_options
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path


def read_summary(folder: Path) -> dict[str, dict[str, str]]:
    """A grid's summary rows by method (its best cell per method)."""
    with (folder / "summary.csv").open() as file:
        return {row["method"]: row for row in csv.DictReader(file) if row["best"] == "True"}


def cell(row: dict[str, str], key: str) -> str:
    return f"{float(row[key + '_mean']):.2f} ± {float(row[key + '_sd']):.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("root", type=Path, help="a folder of grid report folders, one per configuration")
    args = parser.parse_args()
    grids = {folder.name: read_summary(folder) for folder in sorted(args.root.iterdir()) if (folder / "summary.csv").exists()}
    paper = grids.get("paper", {})
    print(f"{'configuration':<32} {'method':<6} {'mean actions':>16} {'vs paper':>9} {'sampled actions':>16} "
          f"{'vs paper':>9} {'distance':>14}")
    for name, rows in sorted(grids.items(), key=lambda item: (item[0] != "paper", item[0])):
        for method, row in sorted(rows.items()):
            base = paper.get(method)
            deltas = [f"{float(row[key]) - float(base[key]):+9.2f}" if base else f"{'':>9}"
                      for key in ("final_return_mean", "final_return_stochastic_mean")]
            print(f"{name:<32} {method:<6} {cell(row, 'final_return'):>16} {deltas[0]} "
                  f"{cell(row, 'final_return_stochastic'):>16} {deltas[1]} {cell(row, 'final_metric'):>14}")


if __name__ == "__main__":
    main()
