"""A one-node SLURM cluster on this machine, for checking ``workflow/profiles/slurm`` for real.

``python -m hairlib.pipeline.slurm up [ROOT]`` (``make slurm-up``) starts munged, slurmctld and slurmd
(Debian's ``slurm-wlm`` and ``munge``; installed with apt-get when missing and allowed) as root, every
config, state, log and socket under ``ROOT`` (default ``/tmp/hairlib-slurm``), with two partitions on
the one node: ``main`` (default) and ``gpu`` (the profile's GPU partition; the node declares one
``gpu`` gres backed by /dev/null, so ``--gres=gpu:1`` requests schedule without a real card).
``down`` stops the daemons by their PID files (slurmd, slurmctld, munged).

Two traps of this setup (../shared/FINDINGS.md): without accounting the executor plugin must poll
``squeue`` (``--slurm-status-command squeue``; ``MinJobAge`` 300 keeps finished jobs visible), and the
plugin's job step drops every ``SLURM_*`` variable before its inner ``srun``, so a ``slurm.conf``
outside ``/etc/slurm`` is lost: :func:`env` puts ``ROOT/bin`` first on PATH, where ``srun``,
``sbatch``, ``squeue``, ``scancel``, ``sinfo`` and ``sacct`` are wrappers that set ``SLURM_CONF``
again.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

DEFAULT_ROOT = Path("/tmp/hairlib-slurm")
DAEMONS = ("slurmctld", "slurmd", "munged")
CLIENTS = ("srun", "sbatch", "squeue", "scancel", "sinfo", "sacct", "scontrol")
PORTS = (16817, 16818)


def missing_packages() -> list[str]:
    """Daemons or clients not on PATH (Debian packages slurm-wlm, munge)."""
    return [b for b in DAEMONS + ("sinfo", "sbatch", "srun", "squeue") if shutil.which(b) is None
            and not Path("/usr/sbin", b).exists()]


def install_packages() -> str | None:
    """apt-get install slurm-wlm munge (as root). None on success, else the reason it cannot."""
    if not missing_packages():
        return None
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        return "slurm-wlm / munge missing and apt-get is unavailable (needs root on Debian)"
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    p = subprocess.run(["apt-get", "install", "-y", "--no-install-recommends", "slurm-wlm", "munge"],
                       capture_output=True, text=True, env=env, timeout=900)
    if p.returncode != 0:
        subprocess.run(["apt-get", "update"], capture_output=True, text=True, env=env, timeout=900)
        p = subprocess.run(["apt-get", "install", "-y", "--no-install-recommends", "slurm-wlm", "munge"],
                           capture_output=True, text=True, env=env, timeout=900)
    if p.returncode != 0 or missing_packages():
        return f"apt-get install slurm-wlm munge failed: {p.stderr.strip()[-400:]}"
    return None


def _sbin(name: str) -> str:
    return shutil.which(name) or str(Path("/usr/sbin", name))


def slurm_conf(root: Path, host: str, cpus: int, mem_mb: int) -> str:
    return f"""# hairlib's one-node test cluster (hairlib.pipeline.slurm)
ClusterName=hairlib
SlurmctldHost={host}
SlurmUser=root
SlurmdUser=root
SlurmctldPort={PORTS[0]}
SlurmdPort={PORTS[1]}
AuthType=auth/munge
AuthInfo=socket={root}/munge/munge.socket
CredType=cred/munge
StateSaveLocation={root}/state
SlurmdSpoolDir={root}/spool
SlurmctldPidFile={root}/slurmctld.pid
SlurmdPidFile={root}/slurmd.pid
SlurmctldLogFile={root}/slurmctld.log
SlurmdLogFile={root}/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
MinJobAge=300
GresTypes=gpu
NodeName={host} CPUs={cpus} RealMemory={mem_mb} Gres=gpu:1 State=UNKNOWN
PartitionName=main Nodes={host} Default=YES MaxTime=INFINITE State=UP
PartitionName=gpu Nodes={host} MaxTime=INFINITE State=UP
"""


def env(root: str | Path = DEFAULT_ROOT) -> dict[str, str]:
    """The environment for clients of the cluster: SLURM_CONF and the wrappers first on PATH."""
    root = Path(root)
    return dict(os.environ, SLURM_CONF=str(root / "slurm.conf"), PATH=f"{root / 'bin'}:{os.environ.get('PATH', '')}")


def _wait(pred, timeout: float, what: str, log: Path | None = None) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if pred():
            return
        time.sleep(0.5)
    tail = log.read_text(errors="replace")[-1500:] if log and log.is_file() else ""
    raise RuntimeError(f"hairlib.pipeline.slurm: {what} not ready after {timeout:.0f} s\n{tail}")


def up(root: str | Path = DEFAULT_ROOT, install: bool = True) -> Path:
    """Start the cluster under ``root``; returns ``root``. Raises RuntimeError with the daemon's log tail."""
    root = Path(root)
    if install:
        reason = install_packages()
        if reason:
            raise RuntimeError(reason)
    if missing_packages():
        raise RuntimeError(f"missing SLURM / munge programs: {missing_packages()}")
    down(root)
    for sub in ("munge", "state", "spool", "bin"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    os.chmod(root / "munge", 0o700)
    host = socket.gethostname().split(".")[0]
    cpus = os.cpu_count() or 1
    mem_mb = int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20 * 0.9)
    (root / "slurm.conf").write_text(slurm_conf(root, host, cpus, mem_mb))
    (root / "gres.conf").write_text(f"NodeName={host} Name=gpu File=/dev/null\n")
    for c in CLIENTS:
        real = shutil.which(c, path="/usr/bin:/usr/sbin:/bin")
        if real:
            w = root / "bin" / c
            w.write_text(f"#!/bin/sh\nexport SLURM_CONF={root / 'slurm.conf'}\nexec {real} \"$@\"\n")
            w.chmod(0o755)
    key = Path("/etc/munge/munge.key")
    if not key.is_file():
        subprocess.run([shutil.which("mungekey") or "/usr/sbin/mungekey", "--create", "--keyfile", str(root / "munge.key")],
                       check=True, capture_output=True)
        key = root / "munge.key"
    subprocess.run([_sbin("munged"), "--force", f"--socket={root}/munge/munge.socket", f"--key-file={key}",
                    f"--pid-file={root}/munged.pid", f"--log-file={root}/munged.log",
                    f"--seed-file={root}/munge/munged.seed"], check=True, capture_output=True, text=True)
    e = env(root)
    subprocess.run([_sbin("slurmctld"), "-f", str(root / "slurm.conf")], check=True, env=e, capture_output=True)
    subprocess.run([_sbin("slurmd"), "-f", str(root / "slurm.conf")], check=True, env=e, capture_output=True)

    def idle() -> bool:
        p = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True, env=e)
        return p.returncode == 0 and "idle" in p.stdout

    _wait(idle, 60, "the node", root / "slurmctld.log")
    return root


def down(root: str | Path = DEFAULT_ROOT) -> None:
    """Stop slurmd, slurmctld and munged by their PID files under ``root`` (SIGTERM, then wait)."""
    root = Path(root)
    for name in ("slurmd", "slurmctld", "munged"):
        pid_file = root / f"{name}.pid"
        if not pid_file.is_file():
            continue
        try:
            pid = int(pid_file.read_text().strip())
            os.kill(pid, signal.SIGTERM)
            for _ in range(40):
                os.kill(pid, 0)
                time.sleep(0.25)
        except (ValueError, ProcessLookupError, PermissionError):
            pass
        pid_file.unlink(missing_ok=True)


def main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[1] not in ("up", "down"):
        print("usage: python -m hairlib.pipeline.slurm up|down [ROOT]", file=sys.stderr)
        return 2
    root = Path(argv[2]) if len(argv) > 2 else DEFAULT_ROOT
    if argv[1] == "up":
        up(root)
        print(f"SLURM up under {root}: export SLURM_CONF={root}/slurm.conf PATH={root}/bin:$PATH")
    else:
        down(root)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
