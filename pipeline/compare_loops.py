"""Two drive runs compared on the loops both drove, loop by loop (`pipeline/driving/paired.py`): per set,
arm and family, each run's successes, the loops only one of them closed, and McNemar's exact p.

    python -m pipeline.compare_loops reports/drive /tmp/other/drive

A p below 0.05 says that so uneven a split of the disagreeing loops is unlikely were the two runs equally
good. Choose on the validation loops only (sets `val`, `val_small`); the test loops' rows are reported.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from omegaconf import OmegaConf

from pipeline.driving.paired import format_rows, pair, paired_rows, read_episodes
from pipeline.runtime.cli import run_stage
from pipeline.runtime.errors import NoUsableInputError


def compare(run_a: Path, run_b: Path) -> str:
    """The paired table of two drive folders, after a line on loops left out for other seeds."""
    a, b = read_episodes(run_a), read_episodes(run_b)
    keys, differing = pair(a, b)
    if not keys:
        raise NoUsableInputError(f"{run_a} and {run_b} drove no loop in common (same set, family, number, "
                                 f"arm and scenario seed)")
    note = (f"{len(differing)} loops driven by both with other scenario seeds (another loop plan or seed) "
            f"are left out\n" if differing else "")
    return note + format_rows(paired_rows(a, b, keys), str(run_a), str(run_b))


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m pipeline.compare_loops",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("a", type=Path, help="a drive stage's folder (its episodes.csv), e.g. reports/drive")
    parser.add_argument("b", type=Path, help="the other run's drive folder")
    args = parser.parse_args(argv)
    run_stage("compare_loops", lambda _: print(compare(args.a, args.b)), load=OmegaConf.create)


if __name__ == "__main__":
    main(sys.argv[1:])
