"""Argument parsing for every `vlga` tool: a usage error raises, so the CLI's one error path prints it as one
line with exit status 2 (argparse alone prints its usage block and exits from inside the tool)."""

from __future__ import annotations

import argparse
from typing import NoReturn


class UsageError(ValueError):
    """A command line a tool cannot parse; the message names the tool and the argument."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse, with ``error`` raising :class:`UsageError` instead of printing usage and exiting."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}; see `{self.prog} --help`")
