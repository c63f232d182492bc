# Snakemake workflow profile, read automatically by `snakemake` from this folder (Snakemake >= 8).
#
# GPU slots: every rule that can use a GPU declares `resources: gpu=1` (coarse, fine, head, masks,
# segnet, strand_vae, hairstyle_textures, diffusion_prior); the global `gpu` resource caps how many
# of them run at once. `make run` passes `--resources gpu=$(GPUS)`, from hairlib.device.gpu_slots():
#   * N GPUs: N, so no two GPU jobs share a card, and `device: auto` puts each on the card with the
#     most free memory (hairlib.device.resolve_device);
#   * no GPU: the CPU count, so the resource does not serialise CPU jobs and the rules' `threads`
#     decide what runs side by side (on 2 cores, the two subjects' 1-thread `coarse` or `fine` jobs).
# The default below, 1, holds for a bare `snakemake` call; by hand:
#   snakemake --cores all --resources gpu=$(.venv/bin/python -c "import hairlib.device as d; print(d.gpu_slots())")
resources:
  - gpu=1
