"""Options and helpers shared by every command, so names and help text never drift."""
from __future__ import annotations

import contextlib
import functools
import math
import os
import sys
import weakref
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

    def _describe_range(self):
        # click would show "x<=None" for a range without bounds
        if self.min is None and self.max is None:
            return "finite"
        return super()._describe_range()


def positive():
    """A finite float > 0."""
    return FloatRange(min=0, min_open=True)


class HalfLapPair(click.ParamType):
    """Two half laps as ``A,B`` (positive half-lap numbers, e.g. ``3,8``) -> ``(A, B)``: the one
    parser of ``laps --compare`` and ``report --compare-pair``. Whether the recording has those
    half laps is the library's question (its error names the missing one)."""

    name = "A,B"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        parts = [p.strip() for p in str(value).split(",")]
        if len(parts) != 2 or not all(p.isdigit() and int(p) > 0 for p in parts):
            self.fail(f"{value!r}: give two half-lap numbers as A,B (e.g. 3,8)", param, ctx)
        return int(parts[0]), int(parts[1])


class OutputOption(click.Option):
    """An option naming a file the command writes (checked against its inputs by guard_command).

    ``formats``: what the command writes there (mcap, parquet, csv, json, html, pdf); a suffix
    that names another format is refused with the right one (a table command that lists csv
    writes CSV for a .csv name, see :func:`table_output`)."""

    def __init__(self, *args, formats=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.formats = tuple(formats) if formats else None




def check_suffix(ctx, param, path):
    """UsageError when ``path``'s suffix names a format ``param`` does not write, or none."""
    if path in (None, "") or not getattr(param, "formats", None):
        return
    from headmon.mcapio.outputs import format_of
    fmt = format_of(path)
    if fmt in param.formats:
        return
    right = " or ".join(f".{f}" for f in param.formats)
    if fmt is None and ctx.params.get("fmt"):
        return  # the format is named (`export --format csv -o table.txt`): any name will do
    if fmt is None:  # no suffix, or one no format has: a file no other tool would know how to open
        suffix = Path(str(path)).suffix
        what = f"an unknown suffix ({suffix})" if suffix else "no suffix"
        raise click.UsageError(f"{path}: {param.opts[-1]} has {what}; `{ctx.command_path}` writes "
                               f"{'/'.join(f.upper() for f in param.formats)} there: name it "
                               f"{Path(str(path)).with_suffix('.' + param.formats[0]).name} ({right}; nothing was "
                               "written)", ctx)
    raise click.UsageError(f"{path}: {param.opts[-1]} names a {fmt.upper()} file, but `{ctx.command_path}` writes "
                           f"{'/'.join(f.upper() for f in param.formats)} there: name it "
                           f"{Path(str(path)).with_suffix('.' + param.formats[0]).name} ({right}; nothing was written)",
                           ctx)


@contextlib.contextmanager
def table_output(output):
    """Where a table command writes its Parquet: ``output`` itself, or, for a ``.csv`` name, a
    temporary Parquet beside it that becomes the CSV (units in the header) when the block
    succeeds; nothing is left on failure."""
    output = Path(output)
    if output.suffix.lower() != ".csv":
        yield output
        return
    import tempfile

    from headmon.inspect import table_to_csv
    fd, tmp = tempfile.mkstemp(prefix=f".{output.name}.", suffix=".parquet", dir=output.parent or ".")
    os.close(fd)
    os.unlink(tmp)   # the stage creates it (and refuses to write over an existing file in some cases)
    try:
        yield Path(tmp)
        table_to_csv(tmp, output)
    finally:
        Path(tmp).unlink(missing_ok=True)


class InPlaceOption(click.Option):
    """An input file the command may rewrite in place on purpose (``calibrate fit --update``)."""


def output_option(help_text="Output file.", required=True, formats=None):
    return click.option("-o", "--output", "output", cls=OutputOption, type=click.Path(dir_okay=False, path_type=Path),
                        required=required, help=help_text, formats=formats)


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
    for op, out in outputs:
        check_suffix(ctx, op, out)


def log_level(quiet: bool, verbose: int) -> int:
    """The logging level of ``-q`` / ``-v`` (before or after the subcommand): errors only with
    -q, INFO with -v, DEBUG with -vv, else WARNING."""
    import logging
    if quiet:
        return logging.ERROR
    return logging.DEBUG if verbose > 1 else (logging.INFO if verbose else logging.WARNING)


def _set_global(ctx, param, value):
    """-q/-v given after the subcommand: the same as before it (the root context holds them)."""
    if not value:
        return
    import logging
    root = ctx.find_root()
    root.ensure_object(dict)
    if param.name == "quiet_after":
        root.obj["quiet"] = True
    else:
        root.obj["verbose"] = root.obj.get("verbose", 0) + value
    logging.getLogger().setLevel(log_level(root.obj.get("quiet", False), root.obj.get("verbose", 0)))


def _add_global_options(cmd: click.Command):
    names = {o for p in cmd.params for o in getattr(p, "opts", [])}
    if "-q" not in names and "--quiet" not in names:
        cmd.params.append(click.Option(["-q", "--quiet", "quiet_after"], is_flag=True, expose_value=False,
                                       callback=_set_global, is_eager=True, help="Only errors (as headmon -q)."))
    if "-v" not in names and "--verbose" not in names:
        cmd.params.append(click.Option(["-v", "--verbose", "verbose_after"], count=True, expose_value=False,
                                       callback=_set_global, is_eager=True,
                                       help="More output; tracebacks on errors (as headmon -v)."))


# what guard_command did already: commands given the global options, callbacks that check paths
_WITH_GLOBALS: weakref.WeakSet[click.Command] = weakref.WeakSet()
_PATHS_CHECKED: weakref.WeakSet[object] = weakref.WeakSet()


def guard_command(cmd: click.Command) -> click.Command:
    """Make ``cmd`` (and a group's subcommands) run :func:`check_paths` before its callback,
    and take the global options -q and -v after the subcommand too."""
    if cmd not in _WITH_GLOBALS:
        _add_global_options(cmd)
        _WITH_GLOBALS.add(cmd)
    if isinstance(cmd, click.Group):
        for sub in cmd.commands.values():
            guard_command(sub)
    if cmd.callback is not None and cmd.callback not in _PATHS_CHECKED:
        callback = cmd.callback

        @functools.wraps(callback)
        def checked(*args, **kwargs):
            check_paths(click.get_current_context())
            return callback(*args, **kwargs)

        _PATHS_CHECKED.add(checked)
        cmd.callback = checked
    return cmd


class StopRequest:
    """What :func:`stop_on_signals` yields: the signal that asked the session to stop (None
    while none came); calling it is the session's ``should_stop()``."""

    def __init__(self):
        self.signal: int | None = None

    def __call__(self) -> bool:
        return self.signal is not None

    @property
    def name(self) -> str:
        import signal
        assert self.signal is not None, "StopRequest.name before a signal came"
        return signal.Signals(self.signal).name


@contextlib.contextmanager
def stop_on_signals():
    """While the block runs, Ctrl-C (SIGINT) and SIGTERM ask a device session (``ingest --port``,
    ``live``) to stop, so it finalises its recording, instead of ending the process; the
    previous handlers come back afterwards."""
    import signal
    stop = StopRequest()

    def handler(signum, frame):
        stop.signal = signum

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for s, h in old.items():
            signal.signal(s, h)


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


def command_line(name: str) -> str:
    """The command line for an output's provenance: :func:`headmon.mcapio.outputs.command_line`
    (the library's one rule; its outputs record the same)."""
    from headmon.mcapio.outputs import command_line as line
    return line(name)
