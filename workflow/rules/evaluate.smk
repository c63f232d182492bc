# Strand metrics against ground truth, and the tables across subjects and methods.


rule baseline:
    input:
        scene="results/{subject}/scene",
    output:
        strands="results/{subject}/baselines/{method}/strands.hair",
    params:
        offset_mm=lambda wc: EVAL["offset_mm"] if wc.method == "gt_offset" else 0.0,
        direction=lambda wc: EVAL["offset_direction"] if wc.method == "gt_offset" else [1.0, 0.0, 0.0],
        code=entry_hash("hairlib.pipeline.evaluate:baseline"),
    log:
        "logs/baseline/{subject}_{method}.log",
    benchmark:
        "results/benchmarks/baseline/{subject}_{method}.tsv"
    wildcard_constraints:
        method=wildcard_regex(BASELINES),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,  # minutes, the time limit asked of a cluster
    script:
        "../scripts/baseline.py"


rule evaluate_strands:
    input:
        pred=predicted_strands,
        scene="results/{subject}/scene",
    output:
        csv="results/{subject}/eval/{method}.csv",
    params:
        settings=evaluation_settings(),
        code=entry_hash("hairlib.pipeline.evaluate:evaluate"),
    log:
        "logs/evaluate_strands/{subject}_{method}.log",
    benchmark:
        "results/benchmarks/evaluate_strands/{subject}_{method}.tsv"
    threads: rule_threads("evaluate_strands", HALF_CORES)
    resources:
        mem_mb=8000,
        runtime=60,  # minutes, the time limit asked of a cluster
    script:
        "../scripts/evaluate_strands.py"


rule tables:
    input:
        csvs=expand("results/{subject}/eval/{method}.csv", subject=EVAL_SUBJECTS, method=EVAL_METHODS),
    output:
        csv="results/tables/strands.csv",
        md="results/tables/strands.md",
        tex="results/tables/strands.tex",
    params:
        code=entry_hash("hairlib.pipeline.evaluate:tables"),
    log:
        "logs/tables/all.log",
    benchmark:
        "results/benchmarks/tables/all.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,  # minutes, the time limit asked of a cluster
    script:
        "../scripts/tables.py"
