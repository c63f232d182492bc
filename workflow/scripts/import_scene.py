"""Rule import_scene: validate a multiview scene folder or convert an H3DS one."""
from hairlib.pipeline import import_scene, setup_logging

setup_logging(snakemake.log[0])
import_scene(snakemake.input.source, snakemake.params.kind, snakemake.output.scene)
