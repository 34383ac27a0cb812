"""``headmon report``: stage outputs -> one self-contained HTML (and PDF) report."""
from __future__ import annotations

from pathlib import Path

import click

from headmon.cli.common import OutputOption, echo, output_option


def _group_compare(inputs):
    """Two sessions from the inputs: two paths, files from two folders, else by provenance."""
    if len(inputs) == 2:
        return [[inputs[0]], [inputs[1]]]
    groups = {}
    for p in inputs:
        groups.setdefault(str(Path(p).parent), []).append(p)
    return list(groups.values()) if len(groups) == 2 else inputs


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("inputs", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@output_option("HTML file to write (self-contained: inline SVG figures, no network needed).", formats=("html",))
@click.option("--pdf", "pdf", cls=OutputOption, type=click.Path(dir_okay=False), is_flag=False, flag_value="", default=None, metavar="[PDF]",
              help="Also write a PDF of the same report (default name: OUTPUT with .pdf). Default: no PDF.")
@click.option("--compare", is_flag=True,
              help="Two sessions side by side (before/after): INPUTS are two folders, or files from two folders.")
@click.option("--title", default=None, help="Report title. Default: 'headmon report: SESSION'.")
@click.option("--name", "names", multiple=True,
              help="Session name (repeat for --compare). Default: the input folder's name.")
def report(inputs, output, pdf, compare, title, names):
    """INPUT... -> report.html

    Sections follow the inputs: raw/imu/fused MCAP (recording, motion), laps.parquet and the
    laps MCAP with /speed (skating), activities.parquet and model.json (activities),
    cal.json and noise.json (calibration). A folder stands for the stage outputs in it.
    The same inputs give a byte-identical file (set SOURCE_DATE_EPOCH to print a build time).

    \b
    Example:
      headmon report out/sk1/ -o out/sk1/report.html
      headmon report fused.mcap speed.mcap laps.parquet -o report.html --pdf
      headmon report --compare out/before/ out/after/ -o compare.html
    """
    from headmon.report import report_file

    pdf_path = None
    if pdf is not None:
        pdf_path = Path(pdf) if pdf else output.with_suffix(".pdf")
    ins = _group_compare(list(inputs)) if compare else list(inputs)
    res = report_file(ins, output, pdf=pdf_path, compare=compare, title=title, names=list(names) or None)
    echo(f"{output}: {len(res['figures'])} figures, sections {', '.join(res['sections'])}, {res['bytes']:,} bytes"
         + (f"; {pdf_path}" if pdf_path else ""))
