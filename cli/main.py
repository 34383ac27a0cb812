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

    def get_command(self, ctx, name):
        target = SUBCOMMANDS.get(name)
        if target is None or self._spec(name) is None:
            return None
        module, attr = target.split(":")
        from headmon.cli.common import guard_command
        return guard_command(getattr(importlib.import_module(module), attr))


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
