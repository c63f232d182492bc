"""Rule segnet: train the small hair/bust segmentation network on synthetic renders."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.preprocess import segnet

setup_logging(snakemake.log[0])
segnet(snakemake.output.model, dict(snakemake.params.config), device=snakemake.params.device,
       threads=snakemake.threads)
