"""Rule synthetic_subject: generate a synthetic subject with ground truth."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.scene import synthetic_subject

setup_logging(snakemake.log[0])
synthetic_subject(snakemake.output.scene, dict(snakemake.params.settings))
