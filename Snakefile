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
include: "workflow/rules/report.smk"  # last: it lists the items of the rules included above


rule all:
    input:
        scenes=expand("results/{subject}/scene", subject=SUBJECT_IDS),
        orientation=expand("results/{subject}/orientation", subject=SUBJECT_IDS),
        head=expand("results/{subject}/head", subject=SUBJECT_IDS),
        masks=expand("results/{subject}/masks", subject=SUBJECT_IDS),
        prior="results/prior/diffusion.pt",
        coarse=expand("results/{subject}/coarse", subject=SUBJECT_IDS),
        surface=expand("results/{subject}/surface", subject=SUBJECT_IDS),
        coarse_table=expand("results/tables/coarse.{ext}", ext=["csv", "md", "tex"]) if COARSE_EVAL_SUBJECTS else [],
        fine=expand("results/{subject}/fine/{method}/strands.hair", subject=SUBJECT_IDS, method=REPORT_FINE_METHODS),
        tables=TABLE_OUTPUTS,
        h3ds=H3DS_OUTPUTS,
        exports=EXPORT_OUTPUTS,
        report=REPORT_OUTPUTS,
    default_target: True
