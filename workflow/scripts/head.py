"""Rule head: fit the FLAME-layout head model to the landmarks of every view (or to a head mesh)."""
from hairlib.pipeline.preprocess import head_fit
from hairlib.pipeline.common import setup_logging

setup_logging(snakemake.log[0])
head_fit(snakemake.input.scene, getattr(snakemake.input, "landmarks", None), snakemake.output.head,
         dict(snakemake.params.config), masks_dir=snakemake.input.masks, device=snakemake.params.device,
         threads=snakemake.threads, mesh=getattr(snakemake.input, "mesh", None))
