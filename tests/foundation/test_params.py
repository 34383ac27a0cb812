"""One mechanism for options: the options a command generates from its parameter dataclass carry
the dataclass's default and help (test_numeric_options.py: none takes NaN or infinity)."""
import math

import click

from headmon.cli.main import cli


def _commands():
    ctx = click.Context(cli)
    for name in cli.list_commands(ctx):
        cmd = cli.get_command(ctx, name)
        if isinstance(cmd, click.Group):
            sub = click.Context(cmd, parent=ctx)
            for s in cmd.list_commands(sub):
                yield f"{name} {s}", cmd.get_command(sub, s)
        else:
            yield name, cmd


COMMANDS = list(_commands())


def test_generated_options_show_the_dataclass_default():
    from headmon.calibrate.files import FitParams
    from headmon.classify.features import FeatureParams
    from headmon.ingest import IngestParams
    from headmon.params import option_name, user_fields
    from headmon.stats import StatsParams

    for cmd_name, cls in (("calibrate fit", FitParams), ("classify train", FeatureParams), ("ingest", IngestParams),
                          ("stats", StatsParams)):
        cmd = dict(COMMANDS)[cmd_name]
        opts = {o.opts[0]: o for o in cmd.params}
        d = cls()
        for f in user_fields(cls):
            o = opts[option_name(f)]
            want = getattr(d, f.name)
            if f.metadata.get("parse") is None:
                assert o.default == want or (isinstance(want, float) and math.isclose(o.default, want)), \
                    (cmd_name, f.name)
            assert f.metadata["help"] in o.help, (cmd_name, f.name)
