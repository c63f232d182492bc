# The hair prior, trained once and shared by every subject (issue #5): strand VAE and the
# hairstyle diffusion prior, under results/prior/. Trainers checkpoint under
# results/prior/checkpoints/ and resume from there after an interruption.


rule strand_dataset:
    output:
        dataset="results/prior/strand_dataset.npz",
    params:
        config=stage_params("strand_dataset", {**config["prior"], "seed": config["seed"]}, "prior"),
        code=entry_hash("hairlib.pipeline.prior:strand_dataset"),
    log:
        "logs/strand_dataset/prior.log",
    benchmark:
        "results/benchmarks/strand_dataset/prior.tsv"
    priority: PRIORITY_PRIOR
    threads: rule_threads("strand_dataset")
    resources:
        mem_mb=4000,
        runtime=60,  # minutes, the time limit asked of a cluster
    script:
        "../scripts/strand_dataset.py"


rule strand_vae:
    input:
        dataset="results/prior/strand_dataset.npz",
    output:
        vae="results/prior/strand_vae.pt",
    params:
        config=stage_params("strand_vae", {"seed": config["seed"]}),
        device=config["device"],
        code=entry_hash("hairlib.pipeline.prior:strand_vae"),
    log:
        "logs/strand_vae/prior.log",
    benchmark:
        "results/benchmarks/strand_vae/prior.tsv"
    priority: PRIORITY_PRIOR
    threads: rule_threads("strand_vae")
    resources:
        mem_mb=6000,
        runtime=720,  # minutes, the time limit asked of a cluster
        gpu=1,
    script:
        "../scripts/strand_vae.py"


rule hairstyle_textures:
    input:
        vae="results/prior/strand_vae.pt",
    output:
        textures="results/prior/textures.npz",
    params:
        config=stage_params("hairstyle_textures", {"seed": config["seed"]}),
        device=config["device"],
        code=entry_hash("hairlib.pipeline.prior:hairstyle_textures"),
    log:
        "logs/hairstyle_textures/prior.log",
    benchmark:
        "results/benchmarks/hairstyle_textures/prior.tsv"
    priority: PRIORITY_PRIOR
    threads: rule_threads("hairstyle_textures")
    resources:
        mem_mb=6000,
        runtime=120,  # minutes, the time limit asked of a cluster
        gpu=1,
    script:
        "../scripts/hairstyle_textures.py"


rule diffusion_prior:
    input:
        textures="results/prior/textures.npz",
        vae="results/prior/strand_vae.pt",
    output:
        diffusion="results/prior/diffusion.pt",
    params:
        config=stage_params("diffusion_prior", {"seed": config["seed"]}, "diffusion"),
        device=config["device"],
        code=entry_hash("hairlib.pipeline.prior:diffusion_prior"),
    log:
        "logs/diffusion_prior/prior.log",
    benchmark:
        "results/benchmarks/diffusion_prior/prior.tsv"
    priority: PRIORITY_PRIOR
    threads: rule_threads("diffusion_prior", ALL_CORES)
    resources:
        mem_mb=8000,
        runtime=720,  # minutes, the time limit asked of a cluster
        gpu=1,
    script:
        "../scripts/diffusion_prior.py"
