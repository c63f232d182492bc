# The batch layer (issue #14): the H3DS protocol, the runtime table, the report's figures and tables.
# Include this file LAST (after every stage's rule file): items whose stage has no rule in the
# workflow are left out of REPORT_OUTPUTS, so the report shows what the run has.
#   H3DS_OUTPUTS    results/tables/h3ds.* (needs rule coarse and h3ds subjects)
#   RUNTIME_OUTPUTS results/tables/runtime.* + plot (reads results/benchmarks/{rule}/{job}.tsv)
#   REPORT_OUTPUTS  every figure and table page marked for `snakemake --report results/report.html`
#   EXPORT_OUTPUTS  results/{subject}/export/fine/: clean strands in config export.formats (abc via bpy)
# The lead adds these to `rule all`; `snakemake --report` then includes every item of the run.

REPORT_DIR = "results/report"


H3DS_SUBJECTS = [sid for sid in ids_of_kind("h3ds")] if has_rule("coarse") else []


rule h3ds_eval:
    input:
        source=lambda wc: SUBJECTS[wc.subject]["path"],
        coarse="results/{subject}/coarse",  # Stage I's folder: hair.ply, bust.ply (metres)
        head="results/{subject}/head",
    output:
        csv="results/{subject}/eval/h3ds_coarse.csv",
    params:
        settings=lambda wc: dict(config.get("h3ds_eval") or {}),
        head_model=lambda wc: head_settings(wc.subject)["model"],
        code=entry_hash("hairlib.pipeline.h3ds:h3ds_eval"),
    log:
        "logs/h3ds_eval/{subject}.log",
    benchmark:
        "results/benchmarks/h3ds_eval/{subject}.tsv"
    wildcard_constraints:
        subject=wildcard_regex(ids_of_kind("h3ds")),
    threads: 1
    resources:
        mem_mb=4000,
        runtime=20,
    script:
        "../scripts/h3ds_eval.py"


rule h3ds_table:
    input:
        csvs=expand("results/{subject}/eval/h3ds_coarse.csv", subject=H3DS_SUBJECTS),
    output:
        csv="results/tables/h3ds.csv",
        md="results/tables/h3ds.md",
        tex="results/tables/h3ds.tex",
    params:
        code=entry_hash("hairlib.pipeline.report:table_h3ds"),
    log:
        "logs/h3ds_table/all.log",
    benchmark:
        "results/benchmarks/h3ds_table/all.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/report_tables.py"


H3DS_OUTPUTS = expand("results/tables/h3ds.{ext}", ext=["csv", "md", "tex"]) if H3DS_SUBJECTS else []


# ------------------------------------------------------------------ per-subject figures
rule report_views:
    input:
        scene="results/{subject}/scene",
    output:
        png=report(f"{REPORT_DIR}/{{subject}}/views.png", caption="../report/views.rst",
                   category="{subject}", subcategory="inputs", labels={"subject": "{subject}", "figure": "input views"}),
    params:
        kind="views",
        code=entry_hash("hairlib.pipeline.report:figure_views"),
    log:
        "logs/report_views/{subject}.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/report_figure.py"


rule report_masks:
    input:
        masks="results/{subject}/masks",
    output:
        png=report(f"{REPORT_DIR}/{{subject}}/masks.png", caption="../report/masks.rst",
                   category="{subject}", subcategory="inputs", labels={"subject": "{subject}", "figure": "masks"}),
    params:
        kind="masks",
        code=entry_hash("hairlib.pipeline.report:figure_masks"),
    log:
        "logs/report_masks/{subject}.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/report_figure.py"


rule report_orientation:
    input:
        orientation="results/{subject}/orientation",
    output:
        png=report(f"{REPORT_DIR}/{{subject}}/orientation.png", caption="../report/orientation.rst",
                   category="{subject}", subcategory="inputs", labels={"subject": "{subject}", "figure": "orientation maps"}),
    params:
        kind="orientation",
        code=entry_hash("hairlib.pipeline.report:figure_orientation"),
    log:
        "logs/report_orientation/{subject}.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/report_figure.py"


rule report_coarse:
    input:
        scene="results/{subject}/scene",
        coarse="results/{subject}/coarse",
    output:
        png=report(f"{REPORT_DIR}/{{subject}}/coarse.png", caption="../report/coarse.rst",
                   category="{subject}", subcategory="Stage I", labels={"subject": "{subject}", "figure": "Stage I meshes"}),
    params:
        kind="coarse",
        code=entry_hash("hairlib.pipeline.report:figure_meshes"),
    log:
        "logs/report_coarse/{subject}.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/report_figure.py"


rule report_strands:
    input:
        scene="results/{subject}/scene",
        strands=predicted_strands,
    output:
        png=report(f"{REPORT_DIR}/{{subject}}/strands_{{method}}.png", caption="../report/strands.rst",
                   category="{subject}", subcategory="strands",
                   labels={"subject": "{subject}", "figure": "strands {method}"}),
    params:
        kind="strands",
        code=entry_hash("hairlib.pipeline.report:figure_strands"),
    log:
        "logs/report_strands/{subject}_{method}.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/report_figure.py"


rule report_fine_curves:
    input:
        curves="results/{subject}/fine/{method}/curves.csv",
    output:
        png=report(f"{REPORT_DIR}/{{subject}}/curves_{{method}}.png", caption="../report/fine_curves.rst",
                   category="{subject}", subcategory="training",
                   labels={"subject": "{subject}", "figure": "Stage II curves {method}"}),
    params:
        kind="fine_curves",
        code=entry_hash("hairlib.pipeline.report:figure_curves"),
    log:
        "logs/report_fine_curves/{subject}_{method}.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/report_figure.py"


# ------------------------------------------------------------------ shared plots and tables
rule report_prior_curves:
    input:
        vae="results/prior/strand_vae.pt",
        diffusion="results/prior/diffusion.pt",
    output:
        png=report(f"{REPORT_DIR}/prior_curves.png", caption="../report/prior_curves.rst",
                   category="prior", labels={"figure": "prior training curves"}),
    params:
        kind="prior_curves",
        runs="results/prior/runs",
        code=entry_hash("hairlib.pipeline.report:figure_curves"),
    log:
        "logs/report_prior_curves/prior.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/report_figure.py"


rule report_fscore:
    input:
        csv="results/tables/{table}.csv",
    output:
        png=report(f"{REPORT_DIR}/fscore_{{table}}.png", caption="../report/fscore.rst",
                   category="tables", labels={"figure": "F-score bars {table}"}),
    params:
        kind="fscore",
        code=entry_hash("hairlib.pipeline.report:figure_fscore"),
    log:
        "logs/report_fscore/{table}.log",
    wildcard_constraints:
        table="strands|ablation",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/report_figure.py"


rule report_table:
    input:
        md="results/tables/{table}.md",
    output:
        html=report(f"{REPORT_DIR}/tables/{{table}}.html", caption="../report/table.rst",
                    category="tables", labels={"table": "{table}"}),
    params:
        kind="table",
        code=entry_hash("hairlib.pipeline.report:table_html"),
    log:
        "logs/report_table/{table}.log",
    wildcard_constraints:
        table="strands|coarse|h3ds|ablation|runtime",
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    script:
        "../scripts/report_figure.py"


rule runtime_table:
    input:
        after=runtime_inputs,
    output:
        csv="results/tables/runtime.csv",
        md="results/tables/runtime.md",
        tex="results/tables/runtime.tex",
        png=report(f"{REPORT_DIR}/runtime.png", caption="../report/runtime.rst", category="runtime",
                   labels={"figure": "runtime per rule"}),
    params:
        bench_dir="results/benchmarks",
        code=entry_hash("hairlib.pipeline.report:table_runtime"),
    log:
        "logs/runtime_table/all.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/report_tables.py"


REPORT_FINE_METHODS = [m for m in ("fine",) if has_rule("fine") and m in FINE_METHODS]


# ------------------------------------------------------------------ exports a user opens
EXPORT = config.get("export") or {}


rule export_strands:
    input:
        strands="results/{subject}/fine/{method}/strands.hair",
        coarse="results/{subject}/coarse",  # bust_sdf.npz inside
        head="results/{subject}/head",
    output:
        export=directory("results/{subject}/export/{method}"),
    params:
        formats=list(EXPORT.get("formats", ["hair", "ply", "usdc"])),
        tolerance_mm=float(EXPORT.get("trim_tolerance_mm", 1.0)),
        bpy_venv=EXPORT.get("bpy_venv", ".venv-bpy"),
        code=entry_hash("hairlib.pipeline.export:export_strands"),
    log:
        "logs/export_strands/{subject}_{method}.log",
    benchmark:
        "results/benchmarks/export_strands/{subject}_{method}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/export_strands.py"


EXPORT_OUTPUTS = (expand("results/{subject}/export/{method}", subject=SUBJECT_IDS, method=REPORT_FINE_METHODS)
                  if has_rule("coarse") else [])


REPORT_ITEMS = report_items()
RUNTIME_OUTPUTS = expand("results/tables/runtime.{ext}", ext=["csv", "md", "tex"]) + [f"{REPORT_DIR}/runtime.png"]
REPORT_OUTPUTS = REPORT_ITEMS + RUNTIME_OUTPUTS + [f"{REPORT_DIR}/tables/runtime.html"]
