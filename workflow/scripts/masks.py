"""Rule masks: hair, bust and person masks per view."""
from hairlib.pipeline.preprocess import masks
from hairlib.pipeline.common import setup_logging

setup_logging(snakemake.log[0])
masks(snakemake.input.scene, snakemake.output.masks, dict(snakemake.params.config),
      segnet=snakemake.input.get("segnet"), device=snakemake.params.device, threads=snakemake.threads,
      venv=snakemake.params.venv)
