"""Studies: many recordings of many people, one sheet, one dataset.

``sheet`` reads and checks the study sheet; ``run`` drives the packaged Snakefile through
Snakemake (local cores or a SLURM cluster); ``tables`` writes the hive-partitioned dataset
and failures.csv; ``query`` opens it in DuckDB; ``report`` summarises it as HTML.
"""
