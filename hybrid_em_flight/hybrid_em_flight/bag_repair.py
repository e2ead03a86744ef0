"""``ros2 run hybrid_em_flight bag_repair BAG``: make a bag whose recorder was killed readable
again (the analog of ``ros2 bag reindex``); a readable bag is left as it is.

ROS-free (rosbags): :func:`hybrid_em_ros.recording.repair_bag` does the work. Exit status 0,
or 2 with one line on stderr for a path that is no bag.
"""

from __future__ import annotations

import argparse
import sys

from hybrid_em_ros.recording import BagError, repair_bag


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bag_repair", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", metavar="BAG", help="the bag directory")
    args = parser.parse_args(argv)
    try:
        report = repair_bag(args.bag)
    except BagError as exc:
        print(f"bag_repair: {exc}", file=sys.stderr)
        return 2
    print(report.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
