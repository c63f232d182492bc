"""Rule fine: Stage II strands of one subject with one method (issue #16)."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.fine import fine
from hairlib.profiles import stage_config

setup_logging(snakemake.log[0])
sub = snakemake.wildcards.subject
cfg = stage_config("fine", snakemake.params.profile, dict(snakemake.params.overrides), key=f"subjects[{sub}].fine")
fine(snakemake.input.scene, snakemake.input.coarse, snakemake.input.surface,
     snakemake.input.head, snakemake.input.vae, snakemake.input.diffusion,
     snakemake.output.strands.rsplit("/", 1)[0], method=snakemake.wildcards.method, cfg=cfg,
     profile=snakemake.params.profile, device=snakemake.params.device, masks_dir=snakemake.input.masks,
     threads=snakemake.threads)
