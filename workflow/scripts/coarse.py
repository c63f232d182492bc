"""Rule coarse: Stage I (hair and bust SDFs, orientation field) of one subject."""
from hairlib.coarse.config import config_from_dict
from hairlib.pipeline.coarse import coarse
from hairlib.pipeline.common import setup_logging

setup_logging(snakemake.log[0])
coarse(snakemake.input.scene, snakemake.input.masks, snakemake.input.orientation, snakemake.input.head,
       snakemake.output.coarse, config_from_dict(dict(snakemake.params.config)),
       threads=snakemake.threads)
