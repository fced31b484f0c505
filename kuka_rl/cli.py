"""Command-line interface: `kuka_rl <command> ...`."""
import sys


def main(argv: list[str] | None = None) -> int:
    print("kuka_rl", argv if argv is not None else sys.argv[1:])
    return 0
