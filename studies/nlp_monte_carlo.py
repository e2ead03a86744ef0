"""Moved: Section VI-C's Monte Carlo is now the ``monte-carlo`` study of ``hybrid-em study``.

    hybrid-em study monte-carlo --out runs/studies/monte-carlo [--instances 100] [--seed 0]

Its instances (battery mass per system uniform in 1000-3000 kg, the NLP and ADMM on each) run
in parallel as a resumable campaign (hybrid_em.studies.sweeps). This script forwards
``--instances``, ``--seed``, ``--architecture``, ``--params`` and ``--out`` to it.
"""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", default="100")
    parser.add_argument("--seed", default="0")
    parser.add_argument("--architecture", default="parallel")
    parser.add_argument("--params", default="paper")
    parser.add_argument("--out", default="runs/studies/monte-carlo")
    args = parser.parse_args(argv)
    from hybrid_em.cli import main as hybrid_em

    return hybrid_em(["study", "monte-carlo", "--out", args.out, "--instances", args.instances,
                      "--seed", args.seed, "--architecture", args.architecture,
                      "--params", args.params])


if __name__ == "__main__":
    sys.exit(main())
