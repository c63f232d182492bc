# Per-view preprocessing of a scene (issue #3): orientation maps now; masks, landmarks and the
# head fit join here as they land.


rule orientation:
    input:
        scene="results/{subject}/scene",
        masks="results/{subject}/masks",
    output:
        maps=directory("results/{subject}/orientation"),
    params:
        config=stage_params("orientation", config.get("orientation"), "orientation"),
        code=entry_hash("hairlib.pipeline.preprocess:orientation"),
    log:
        "logs/orientation/{subject}.log",
    benchmark:
        "results/benchmarks/orientation/{subject}.tsv"
    threads: rule_threads("orientation", HALF_CORES)
    resources:
        mem_mb=4000,
        runtime=30,  # minutes, the time limit asked of a cluster
    script:
        "../scripts/orientation.py"


rule landmarks:
    input:
        scene="results/{subject}/scene",
    output:
        landmarks=directory("results/{subject}/landmarks"),
    params:
        config=lambda wc: landmark_settings(wc.subject),
        venv=lambda wc: mediapipe_venv(landmark_backend(wc.subject) == "mediapipe"),
        code=entry_hash("hairlib.pipeline.preprocess:landmarks"),
    log:
        "logs/landmarks/{subject}.log",
    benchmark:
        "results/benchmarks/landmarks/{subject}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,  # minutes, the time limit asked of a cluster
    script:
        "../scripts/landmarks.py"


rule head:
    input:
        unpack(head_inputs),
    output:
        head=directory("results/{subject}/head"),
    params:
        config=lambda wc: head_settings(wc.subject),
        device=config["device"],
        code=entry_hash("hairlib.pipeline.preprocess:head_fit"),
    log:
        "logs/head/{subject}.log",
    benchmark:
        "results/benchmarks/head/{subject}.tsv"
    threads: rule_threads("head", HALF_CORES)
    resources:
        mem_mb=4000,
        runtime=30,  # minutes, the time limit asked of a cluster
        gpu=1,
    script:
        "../scripts/head.py"


rule masks:
    input:
        unpack(mask_inputs),
    output:
        masks=directory("results/{subject}/masks"),
    params:
        config=lambda wc: mask_settings(wc.subject),
        venv=lambda wc: mediapipe_venv(mask_backend(wc.subject) == "portrait"),
        device=config["device"],
        code=entry_hash("hairlib.pipeline.preprocess:masks"),
    log:
        "logs/masks/{subject}.log",
    benchmark:
        "results/benchmarks/masks/{subject}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,  # minutes, the time limit asked of a cluster
        gpu=1,
    script:
        "../scripts/masks.py"


rule segnet:
    output:
        model="results/models/segnet.pt",
    params:
        config=stage_params("segnet", {"seed": config["seed"]}),
        device=config["device"],
        code=entry_hash("hairlib.pipeline.preprocess:segnet"),
    log:
        "logs/segnet/model.log",
    benchmark:
        "results/benchmarks/segnet/model.tsv"
    threads: 1  # OpenMP spin: 1 thread trained ~16x faster than 2 on the shared 2-core CPU (train_segnet)
    resources:
        mem_mb=6000,
        runtime=240,  # minutes, the time limit asked of a cluster
        gpu=1,
    script:
        "../scripts/segnet.py"
