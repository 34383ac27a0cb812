"""``headmon info``: what is in a headmon file."""
import json

import click

from headmon.inspect import format_summary, summarize


@click.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=str))
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary (one object per file, as a list when several).")
def info(files, as_json):
    """FILE -> a summary: channels, message counts, time span, gaps, metadata.

    Reads any headmon file: MCAP stage files, Parquet tables, JSON calibrations/models.

    \b
    Example:
      headmon info raw.mcap
      headmon info --json fused.mcap | jq .topics
    """
    summaries = [summarize(f) for f in files]
    if as_json:
        click.echo(json.dumps(summaries[0] if len(summaries) == 1 else summaries, indent=2, default=str))
    else:
        click.echo("\n\n".join(format_summary(s) for s in summaries))
