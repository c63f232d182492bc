# The visible hair surface S (rule visible_surface, issue #13) and Stage I's figures against the
# ground truth of synthetic subjects (rules coarse_metrics, coarse_table).
# (helpers surface_config and COARSE_EVAL_SUBJECTS live in common.smk)


rule visible_surface:
    input:
        coarse="results/{subject}/coarse",
        scene="results/{subject}/scene",
        head="results/{subject}/head",
    output:
        surface=directory("results/{subject}/surface"),
    params:
        config=surface_config,
        code=entry_hash("hairlib.pipeline.surface:visible_surface"),
    log:
        "logs/visible_surface/{subject}.log",
    benchmark:
        "results/benchmarks/visible_surface/{subject}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
    script:
        "../scripts/visible_surface.py"


rule coarse_metrics:
    input:
        coarse="results/{subject}/coarse",
        surface="results/{subject}/surface",
        scene="results/{subject}/scene",
        orientation="results/{subject}/orientation",
    output:
        metrics="results/{subject}/eval/coarse/metrics.json",
    params:
        code=entry_hash("hairlib.pipeline.surface:coarse_metrics"),
    wildcard_constraints:
        subject=wildcard_regex(COARSE_EVAL_SUBJECTS),
    log:
        "logs/coarse_metrics/{subject}.log",
    benchmark:
        "results/benchmarks/coarse_metrics/{subject}.tsv"
    threads: 1
    resources:
        mem_mb=6000,
    script:
        "../scripts/coarse_metrics.py"


rule coarse_table:
    input:
        metrics=expand("results/{subject}/eval/coarse/metrics.json", subject=COARSE_EVAL_SUBJECTS),
    output:
        csv="results/tables/coarse.csv",
        md="results/tables/coarse.md",
        tex="results/tables/coarse.tex",
    params:
        code=entry_hash("hairlib.pipeline.surface:coarse_table"),
    log:
        "logs/coarse_table/all.log",
    benchmark:
        "results/benchmarks/coarse_table/all.tsv"
    threads: 1
    resources:
        mem_mb=1000,
    script:
        "../scripts/coarse_table.py"
