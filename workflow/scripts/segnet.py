"""Rule segnet: train the small hair/bust segmentation network on synthetic renders."""
from hairlib.pipeline.preprocess import segnet
from hairlib.pipeline.common import setup_logging

setup_logging(snakemake.log[0])
segnet(snakemake.output.model, profile=snakemake.params.profile, device=snakemake.params.device,
       seed=int(snakemake.params.seed))
