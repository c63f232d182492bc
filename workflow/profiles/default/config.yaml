# Snakemake workflow profile, read automatically by `snakemake` from this folder (Snakemake >= 8).
#
# GPU slots: every rule that can use a GPU declares `resources: gpu=1` (head, masks, segnet,
# strand_vae, hairstyle_textures, diffusion_prior); the global `gpu` resource below caps how many of
# them run at once. The count is the number of CUDA devices torch sees, at least 1:
#   * N GPUs: N GPU jobs at a time, and `device: auto` puts each on the card with the most free
#     memory (hairlib.device.resolve_device);
#   * no GPU: 1, so those jobs (then on the CPU) run one at a time instead of fighting for the
#     cores; a limit of 0 would stop them from running at all.
# `make run` computes it (GPUS, from torch.cuda.device_count()) and passes `--resources gpu=$(GPUS)`,
# which overrides this default of 1; by hand:
#   snakemake --cores all --resources gpu=$(.venv/bin/python -c "import hairlib.device as d; print(max(1, d.gpu_count()))")
resources:
  - gpu=1
