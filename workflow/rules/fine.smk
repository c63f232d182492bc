# Stage II (issue #16): strands fitted per subject and method, and the ablation target.
from hairlib.fine.config import ALL_METHODS as FINE_METHODS


rule fine:
    input:
        scene="results/{subject}/scene",
        head="results/{subject}/head",
        masks="results/{subject}/masks",
        coarse="results/{subject}/coarse",
        surface="results/{subject}/surface",
        vae="results/prior/strand_vae.pt",
        diffusion="results/prior/diffusion.pt",
    output:
        strands="results/{subject}/fine/{method}/strands.hair",
        ply="results/{subject}/fine/{method}/strands.ply",
        usdc="results/{subject}/fine/{method}/strands.usdc",
        config="results/{subject}/fine/{method}/config.json",
        metrics="results/{subject}/fine/{method}/metrics.json",
        curves="results/{subject}/fine/{method}/curves.csv",
    params:
        profile=PROFILE,
        device=config["device"],
        overrides=fine_overrides,
        code=entry_hash("hairlib.pipeline.fine:fine"),
    log:
        "logs/fine/{subject}_{method}.log",
    benchmark:
        "results/benchmarks/fine/{subject}_{method}.tsv"
    wildcard_constraints:
        method=wildcard_regex(FINE_METHODS),
    priority: PRIORITY_PRIOR
    threads: rule_threads("fine")
    resources:
        mem_mb=8000,
        gpu=1,
    script:
        "../scripts/fine.py"


rule ablation:
    input:
        strands=expand("results/{subject}/fine/{method}/strands.hair", subject=SUBJECT_IDS, method=FINE_METHODS),
        csvs=expand("results/{subject}/eval/{method}.csv", subject=EVAL_SUBJECTS, method=FINE_METHODS),
    output:
        csv="results/tables/ablation.csv",
        md="results/tables/ablation.md",
        tex="results/tables/ablation.tex",
    params:
        code=entry_hash("hairlib.pipeline.evaluate:tables"),
    log:
        "logs/ablation/all.log",
    benchmark:
        "results/benchmarks/ablation/all.tsv"
    threads: 1
    resources:
        mem_mb=1000,
    script:
        "../scripts/tables.py"
