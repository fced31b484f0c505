"""ROS 2 sim_node: entry point reserved for the node graph (issue 4), not built yet."""

import sys


def main(args: list[str] | None = None) -> int:
    print("sim_node is not implemented yet: the ROS 2 node graph is planned (see docs/ and the open issues). "
          "Use 'kuka_rl demo' for the in-process environment.", file=sys.stderr)
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
