"""Options and helpers shared by every command, so names and help text never drift."""
from __future__ import annotations

import contextlib
import functools
import math
import os
import sys
from pathlib import Path

import click

from headmon.errors import HeadmonError


class FloatRange(click.FloatRange):
    """click's FloatRange that also refuses NaN and infinity (every comparison with NaN is false,
    so click lets it through any range). Every numeric option of headmon uses this one."""

    def convert(self, value, param, ctx):
        rv = super().convert(value, param, ctx)
        if not math.isfinite(rv):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return rv


def positive():
    """A finite float > 0."""
    return FloatRange(min=0, min_open=True)


class OutputOption(click.Option):
    """An option naming a file the command writes (checked against its inputs by guard_command)."""


class InPlaceOption(click.Option):
    """An input file the command may rewrite in place on purpose (``calibrate fit --update``)."""


def output_option(help_text="Output file.", required=True):
    return click.option("-o", "--output", "output", cls=OutputOption, type=click.Path(dir_okay=False, path_type=Path),
                        required=required, help=help_text)


def _paths(value):
    if value is None or value == "":
        return []
    if isinstance(value, (list, tuple)):
        return [v for v in value if v not in (None, "")]
    return [value]


def _same(a, b) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet): compare the names
        return Path(a).resolve() == Path(b).resolve()


def check_paths(ctx: click.Context):
    """Refuse an output that is one of the command's inputs, or two outputs that are one file.

    Every stage writes to a temporary file and renames it over the target, so ``-o`` naming
    an input would silently replace the recording with the stage's result.
    """
    params = [p for p in ctx.command.params if isinstance(p.type, click.Path)]
    outputs = [(p, v) for p in params if isinstance(p, OutputOption) for v in _paths(ctx.params.get(p.name))]
    inputs = [(p, v) for p in params if not isinstance(p, (OutputOption, InPlaceOption))
              for v in _paths(ctx.params.get(p.name))]
    for k, (op, out) in enumerate(outputs):
        for ip, src in inputs:
            if _same(out, src):
                raise click.UsageError(f"{out}: {op.opts[-1]} names the input file ({ip.human_readable_name}); "
                                       "write the output to another file (nothing was changed)", ctx)
        for op2, out2 in outputs[k + 1:]:
            if _same(out, out2):
                raise click.UsageError(f"{out}: {op.opts[-1]} and {op2.opts[-1]} name the same file; "
                                       "give them different names", ctx)


def guard_command(cmd: click.Command) -> click.Command:
    """Make ``cmd`` (and a group's subcommands) run :func:`check_paths` before its callback."""
    if isinstance(cmd, click.Group):
        for sub in cmd.commands.values():
            guard_command(sub)
    if cmd.callback is not None and not getattr(cmd.callback, "_paths_checked", False):
        callback = cmd.callback

        @functools.wraps(callback)
        def checked(*args, **kwargs):
            check_paths(click.get_current_context())
            return callback(*args, **kwargs)

        checked._paths_checked = True
        cmd.callback = checked
    return cmd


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


@contextlib.contextmanager
def batch_progress(label):
    """A percent progress bar (:func:`progress`) fed by a stage's ``on_batch(done, total)``
    callback, which this yields."""
    with progress(length=100, label=label) as bar:
        shown = [0]

        def on_batch(done, total):
            pct = int(100 * done / max(total, 1))
            bar.update(pct - shown[0])
            shown[0] = pct

        yield on_batch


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
