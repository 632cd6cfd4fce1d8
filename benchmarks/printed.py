"""What a benchmark prints as it measures, kept to write into a page's generated block (``--doc``)."""

from __future__ import annotations

from lab.analysis.readme import replace_block

import argparse
from pathlib import Path


class Printed:
    """The lines a benchmark has printed, in order; ``write`` puts them into a page's block."""

    def __init__(self, *lines: str) -> None:
        self.lines: list[str] = []
        for line in lines:
            self.add(line)

    def add(self, line: str) -> None:
        """Print ``line`` now and keep it."""
        self.lines.append(line)
        print(line, flush=True)

    def write(self, doc: Path | None, block: str) -> None:
        """The lines into ``doc``'s ``<!-- block -->``; nothing without a ``doc``."""
        if doc is not None:
            replace_block(doc, block, "\n".join(self.lines))


def printed_parser(description: str, block: str) -> argparse.ArgumentParser:
    """A benchmark's command line: ``description`` (its module's docstring) as its help, flags
    never abbreviated, and ``--doc FILE``, which puts what it prints into ``FILE``'s ``block``."""
    parser = argparse.ArgumentParser(description=description, allow_abbrev=False,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--doc", type=Path, default=None, metavar="FILE",
                        help=f"also put what it prints into this file's <!-- {block} --> block")
    return parser
