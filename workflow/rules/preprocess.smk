# Per-view preprocessing of a scene (issue #3): orientation maps now; masks, landmarks and the
# head fit join here as they land.


rule orientation:
    input:
        scene="results/{subject}/scene",
    output:
        maps=directory("results/{subject}/orientation"),
    params:
        code=code_hash("preprocess", "io"),
    log:
        "logs/orientation/{subject}.log",
    benchmark:
        "benchmarks/orientation/{subject}.tsv"
    threads: workflow.cores
    resources:
        mem_mb=4000,
    script:
        "../scripts/orientation.py"
