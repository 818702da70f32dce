"""`--check`: a command's refusals before its work, and nothing else.

Every command that computes or writes (`simulate`, `batch`, `compare`, `tune`, `reproduce`,
`run`, `drive`) takes ``--check``. With it, the command parses and checks its arguments and
what they name as it does before its first run, through the same functions: the output
directory, the files read, the memory and free space a run needs, the reference's feasibility,
a campaign's plan. Then it prints what it would do in one line and exits 0, without computing,
compiling or writing anything; a bad argument is refused exactly as without ``--check`` (one
line, exit 2). A campaign meant for a cluster, a long tune or a drive on the robot can be
checked first on a laptop.

What ``--check`` cannot know is what only the work finds out: a run that diverges, a robot that
does not answer (`drive --check` never opens the port, so the line-rate check it makes for a
``--baud`` or ``--robot`` given is made, but not the one for a rate learnt from the robot).
"""
from __future__ import annotations

import argparse

HELP = ("check the arguments and what they name (output directory, files, memory, feasibility) "
        "as the command does before its work, say what it would do, and exit 0 without computing "
        "or writing anything")


def add_check(parser: argparse.ArgumentParser) -> None:
    """Give `parser` the ``--check`` flag (``args.check``)."""
    parser.add_argument("--check", action="store_true", help=HELP)


def passed(prog: str, would: str) -> int:
    """Print the one line of a passed check for `prog` ("ismc batch") that would do `would`
    ("run 20000 runs ..."); returns the exit code, 0."""
    print(f"{prog} --check: every check passed; it would {would}; nothing was computed or written",
          flush=True)
    return 0
