"""``headmon export``: one MCAP topic as a Parquet or CSV table, one of our Parquet tables as CSV,
or an MCAP with a message per sample (for Foxglove's plots)."""
import click

from headmon.cli.common import echo, output_option
from headmon.inspect import export as export_topic


#: output suffixes that name a format (other suffixes need --format)


@click.command()
@click.argument("mcap_file", metavar="IN", type=click.Path(path_type=str))
@output_option("Output: a table, .parquet or .csv (one row per sample), or .mcap (a message per sample).",
               formats=("parquet", "csv", "mcap"))
@click.option("--topic", "-t", default=None,
              help="Topic to export. Default: /imu if present, else the first topic; to .mcap: every topic.")
@click.option("--format", "fmt", type=click.Choice(["parquet", "csv", "mcap"]), default=None,
              help="Output format. Default: from the output's suffix (.parquet, .csv or .mcap; another suffix "
                   "needs --format, and --format must agree with .parquet/.pq/.csv/.mcap).")
def export(mcap_file, output, topic, fmt):
    """IN.mcap -> OUT.parquet | OUT.csv: a table of one topic, vectors split into _x/_y/_z columns;
    IN.parquet (laps, activities, stats) -> OUT.csv with the units in the header; IN.mcap ->
    OUT.mcap: every topic with one message per sample (stage files store 100 samples a message;
    Foxglove's Plot panel plots a value per message), linked and derived topics written out.

    An MCAP's CSV starts with a '# headmon {...}' line holding the recording's device facts, so
    `headmon ingest OUT.csv` gives the recording back (device id, times, sample index).

    \b
    Example:
      headmon export fused.mcap --topic /orientation -o orientation.parquet
      headmon export raw.mcap -o imu.csv
      headmon export laps.parquet -o laps.csv
      headmon export fused.mcap -o fused-per-sample.mcap
    """
    from headmon.mcapio.outputs import format_of
    suffix_fmt = format_of(output)
    if fmt is not None and suffix_fmt is not None and suffix_fmt != fmt:
        raise click.BadParameter(f"--format {fmt} contradicts the output's suffix {output.suffix} ({output}); "
                                 f"name the output {output.with_suffix('.' + fmt).name} or leave --format out "
                                 "(nothing was written)", param_hint="'--format'")
    r = export_topic(mcap_file, output, topic=topic, fmt=fmt)
    echo(f"wrote {r['rows']:,} {r.get('unit', 'rows')} of {r['topic'] or r.get('table')} to {r['output']}")
