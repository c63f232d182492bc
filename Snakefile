# hairlib: strand-based hair reconstruction (after Neural Haircut), one rule file per stage.
# All computation lives in the installed package `hairlib`; rules only wire files together.
from snakemake.utils import min_version

min_version("9.0")


configfile: "config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/scene.smk"
include: "workflow/rules/preprocess.smk"
include: "workflow/rules/prior.smk"
include: "workflow/rules/coarse.smk"
include: "workflow/rules/surface.smk"
include: "workflow/rules/fine.smk"
include: "workflow/rules/evaluate.smk"


rule all:
    input:
        scenes=expand("results/{subject}/scene", subject=SUBJECT_IDS),
        orientation=expand("results/{subject}/orientation", subject=SUBJECT_IDS),
        head=expand("results/{subject}/head", subject=SUBJECT_IDS),
        masks=expand("results/{subject}/masks", subject=SUBJECT_IDS),
        prior="results/prior/diffusion.pt",
        tables=TABLE_OUTPUTS,
    default_target: True
