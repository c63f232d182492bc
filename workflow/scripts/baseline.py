"""Rule baseline: reference predictions (ground truth, ground truth moved by a known offset)."""
from hairlib.pipeline.evaluate import baseline
from hairlib.pipeline.common import setup_logging

setup_logging(snakemake.log[0])
baseline(snakemake.input.scene, snakemake.wildcards.method, snakemake.output.strands,
         offset_mm=float(snakemake.params.offset_mm), direction=list(snakemake.params.direction))
