"""Options and helpers shared by every command, so names and help text never drift."""
from __future__ import annotations

import sys
from pathlib import Path

import click

from headmon.errors import HeadmonError


def output_option(help_text="Output file.", required=True):
    return click.option("-o", "--output", "output", type=click.Path(dir_okay=False, path_type=Path),
                        required=required, help=help_text)


def strict_option(f):
    return click.option("--strict", is_flag=True,
                        help="Fail (exit 1) on the first corrupt frame or block instead of skipping and counting it.")(f)


def seed_option(f):
    return click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")(f)


def is_interactive() -> bool:
    """True when stderr is a terminal: progress bars only then (quiet in cron and CI)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def progress(iterable=None, length=None, label="", ctx=None):
    """A click progress bar on a terminal; a silent pass-through otherwise."""
    ctx = ctx or click.get_current_context(silent=True)
    quiet = bool(ctx and ctx.find_root().obj and ctx.find_root().obj.get("quiet"))
    if quiet or not is_interactive():
        return _Silent(iterable)
    return click.progressbar(iterable, length=length, label=label, file=sys.stderr)


class _Silent:
    def __init__(self, iterable):
        self.iterable = iterable

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def __iter__(self):
        return iter(self.iterable)

    def update(self, n):
        pass


def echo(msg, ctx=None):
    """Print a status line to stderr unless -q was given."""
    ctx = ctx or click.get_current_context(silent=True)
    if ctx and ctx.find_root().obj and ctx.find_root().obj.get("quiet"):
        return
    click.echo(msg, err=True)


def fail(msg):
    """Raise a one-line user error."""
    raise HeadmonError(msg)
