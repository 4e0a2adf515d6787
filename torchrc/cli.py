"""The ``torchrc`` command line."""
import sys


def main(argv=None):
    print("torchrc: no subcommands yet", file=sys.stderr)
    return 0
