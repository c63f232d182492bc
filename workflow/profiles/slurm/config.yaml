# Snakemake profile for a SLURM cluster (snakemake-executor-plugin-slurm 2.x):
#   snakemake --profile workflow/profiles/slurm --configfile config.yaml
# Every job is one sbatch submission; threads -> --cpus-per-task, mem_mb -> --mem, runtime (minutes)
# -> --time, and the GPU rules' `gpu=1` -> --gpus=1 in the partition set below. The rules' own
# resources (workflow/rules/*.smk) are the defaults; override any of them here per rule.
#
# Edit for your cluster:
#   * slurm_partition: your CPU partition (default-resources) and your GPU partition (set-resources);
#   * slurm_account: add `slurm_account=<account>` to default-resources if your site requires one;
#   * a cluster without accounting (no slurmdbd, `sacct` fails): add `slurm-status-command: squeue`,
#     else the executor waits for sacct for ever (../shared/FINDINGS.md, tested in tests/test_slurm.py).
executor: slurm
jobs: 50                      # jobs queued or running at once
cores: 256                    # CPUs across all jobs; rules with `threads: workflow.cores` need a total
max-threads: 8                # the most CPUs one job asks for: at most the CPUs of your nodes
latency-wait: 60              # seconds to wait for outputs on a shared file system
keep-going: true              # one failing subject does not stop the others
rerun-incomplete: true
printshellcmds: true
resources:
  - gpu=16                    # GPU jobs in flight at once (the workflow profile caps it at 1 locally)
default-resources:
  - slurm_partition=main
  - mem_mb=2000
  - runtime=60
set-resources:
  # rules that use a GPU when one is there (resources gpu=1): to the GPU partition
  head:
    slurm_partition: gpu
  masks:
    slurm_partition: gpu
  segnet:
    slurm_partition: gpu
  strand_vae:
    slurm_partition: gpu
  hairstyle_textures:
    slurm_partition: gpu
  diffusion_prior:
    slurm_partition: gpu
  coarse:
    slurm_partition: gpu
  fine:
    slurm_partition: gpu
