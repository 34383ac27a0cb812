"""The ``headmon`` command: one click group, one subcommand per stage.

Subcommands are imported lazily so that ``headmon --help`` and a stage that needs only
numpy do not pay for importing matplotlib, scipy or pyserial.
"""
from __future__ import annotations

import contextlib
import importlib
import logging
import signal
import sys
import warnings

import click

from headmon import __version__
from headmon.errors import HeadmonError

#: modules of cli/ that are not commands
_HELPERS = {"main", "common", "params"}
#: the order ``headmon --help`` lists the stages in (the data flow); a command not named here
#: comes after them, alphabetically
_ORDER = ("simulate", "ingest", "calibrate", "fuse", "classify", "laps", "stats", "report", "export", "info", "live",
          "study")


def _discover() -> dict:
    """name -> "module:attribute" of every command: each module ``cli/NAME.py`` (other than the
    helpers) defines the click command ``NAME``, so adding a stage's cli module is all it takes.
    Found from the file names, without importing the modules (``headmon --help`` stays fast)."""
    import pkgutil

    import headmon.cli

    names = [m.name for m in pkgutil.iter_modules(headmon.cli.__path__)
             if not m.name.startswith("_") and m.name not in _HELPERS]
    names.sort(key=lambda n: (_ORDER.index(n) if n in _ORDER else len(_ORDER), n))
    return {n: f"headmon.cli.{n}:{n}" for n in names}


SUBCOMMANDS = _discover()

CONTEXT_SETTINGS = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


class LazyGroup(click.Group):
    def list_commands(self, ctx):
        return [name for name in SUBCOMMANDS if self._spec(name) is not None]

    @staticmethod
    def _spec(name):
        target = SUBCOMMANDS.get(name)
        if target is None:
            return None
        module = target.split(":")[0]
        return importlib.util.find_spec(module)

    def format_commands(self, ctx, formatter):
        """The command list of ``headmon --help`` from each module's source, not by importing
        it: importing every stage (classify pulls in scipy.signal) made ``--help`` take
        seconds. The text is click's own short help of the command (its ``short_help=``, else
        its docstring's first sentence), as ``headmon NAME -h`` shows it."""
        names = self.list_commands(ctx)
        limit = formatter.width - 6 - max((len(n) for n in names), default=0)  # as click.Group does
        rows = []
        for name in names:
            text = _short_help(name, limit)
            if text is None:  # a module whose source cannot be read: ask click
                cmd = self.get_command(ctx, name)
                text = cmd.get_short_help_str(limit) if cmd is not None and not cmd.hidden else None
            if text is not None:
                rows.append((name, text))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)

    def get_command(self, ctx, name):
        target = SUBCOMMANDS.get(name)
        if target is None or self._spec(name) is None:
            return None
        module, attr = target.split(":")
        from headmon.cli.common import guard_command
        return guard_command(getattr(importlib.import_module(module), attr))


def _short_help(name, limit=45):
    """Short help of command ``name`` read from its module's source (the ``short_help=`` of its
    ``@click.command``/``@click.group`` decorator, else its docstring), or None when the
    source is not found; ``limit`` is click's default width for it."""
    import ast

    module, attr = SUBCOMMANDS[name].split(":")
    spec = importlib.util.find_spec(module)
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        return None
    try:
        tree = ast.parse(open(spec.origin, encoding="utf-8").read())
    except (OSError, SyntaxError):
        return None
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name == attr:
            for dec in node.decorator_list:
                if isinstance(dec, ast.Call):
                    for kw in dec.keywords:
                        if kw.arg == "short_help" and isinstance(kw.value, ast.Constant) and isinstance(kw.value.value, str):
                            return click.Command(attr, short_help=kw.value.value).get_short_help_str(limit)
            # click's own shortening, on a command that only has the help text
            return click.Command(attr, help=ast.get_docstring(node, clean=True)).get_short_help_str(limit)
    return None


@click.group(cls=LazyGroup, context_settings=CONTEXT_SETTINGS)
@click.version_option(__version__, "-V", "--version", prog_name="headmon")
@click.option("-v", "--verbose", count=True, help="More output; -v also shows tracebacks on errors.")
@click.option("-q", "--quiet", is_flag=True, help="Only errors.")
@click.pass_context
def cli(ctx, verbose, quiet):
    """Head-motion monitoring: device logs -> calibrated IMU -> orientation -> laps,
    activities and reports.

    Every stage reads files and writes files (MCAP, Parquet, JSON, HTML), so stages chain
    in Makefiles, cron jobs and CI.

    \b
    Example:
      headmon simulate skate -o sess/ --seed 1
      headmon ingest sess/sd/ -o raw.mcap
      headmon info raw.mcap
    """
    ctx.ensure_object(dict)
    ctx.with_resource(_warnings_as_lines())
    ctx.obj["verbose"] = verbose
    ctx.obj["quiet"] = quiet
    from headmon.cli.common import log_level
    logging.basicConfig(level=log_level(quiet, verbose), format="%(levelname)s: %(message)s", stream=sys.stderr,
                        force=True)


def _terminated(signum, frame):
    # SIGTERM (kill, make and cron timeouts) would otherwise end the process without
    # unwinding, leaving the stage's temporary output beside the target; exiting through
    # SystemExit runs every cleanup on the way out. 128 + 15 is the shell's convention.
    raise SystemExit(143)


@contextlib.contextmanager
def _warnings_as_lines():
    """For the command's run: every library warning (HeadmonWarning) as one 'Warning: ...'
    line on stderr when it happens (not with -q), other warnings as before; the previous
    warning settings come back afterwards (the CLI may run inside another program)."""
    from headmon.cli.common import echo
    from headmon.errors import HeadmonWarning

    with warnings.catch_warnings():
        previous = warnings.showwarning

        def show(message, category, *args, **kwargs):
            if issubclass(category, HeadmonWarning):
                echo(f"Warning: {message}")
            else:
                previous(message, category, *args, **kwargs)

        warnings.simplefilter("always", HeadmonWarning)
        warnings.showwarning = show
        yield


def main(argv=None):
    """Entry point: run the CLI and turn library errors into one line and exit code 1."""
    try:
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            signal.signal(signal.SIGTERM, _terminated)
    except ValueError:  # not the main thread (an embedding application): leave its signals alone
        pass
    verbose = any(a == "-v" or a == "--verbose" or (a.startswith("-v") and set(a[1:]) == {"v"}) for a in (argv or sys.argv[1:]))
    try:
        cli.main(args=argv, prog_name="headmon", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("Aborted.", err=True)
        sys.exit(130)
    except click.ClickException as e:
        e.show()
        sys.exit(e.exit_code)
    except click.exceptions.Exit as e:
        sys.exit(e.exit_code)
    except HeadmonError as e:
        if verbose:
            raise
        click.echo(f"Error: {e}", err=True)
        sys.exit(1)
    except KeyboardInterrupt:
        click.echo("Interrupted.", err=True)
        sys.exit(130)
    except BrokenPipeError:
        sys.exit(1)
    except (OSError, ValueError) as e:
        if verbose:
            raise
        click.echo(f"Error: {e}", err=True)
        sys.exit(1)


if __name__ == "__main__":
    main()
