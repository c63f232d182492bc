"""Run Snakemake over a batch and, when jobs fail, name each failed job's subject and log.

``make run`` calls ``python -m hairlib.pipeline.batch <snakemake> --keep-going ...``: Snakemake's
output passes through unchanged (one failing subject does not stop the others under
``--keep-going``); afterwards, if it ended non-zero, a summary lists every failed job (rule, subject
and the other wildcards, log file) with the last lines of its log, and the wrapper exits with
Snakemake's status.

Each job's log starts with its resolved config and ends with its timings
(:func:`hairlib.pipeline.common.log_job_start`, called by ``setup_logging`` in every rule's script).
"""

from __future__ import annotations

import logging
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger("hairlib")
TAIL_LINES = 15
_ERROR = re.compile(r"^Error in rule (\S+):\s*$")
_START = re.compile(r"^(local)?rule (\S+):\s*$")
_FIELD = re.compile(r"^\s+(\w+):\s*(.*)$")


@dataclass
class FailedJob:
    rule: str
    wildcards: dict[str, str] = field(default_factory=dict)
    logs: list[str] = field(default_factory=list)

    @property
    def subject(self) -> str | None:
        return self.wildcards.get("subject")


def _blocks(output: str):
    """(header, fields) of each indented block Snakemake prints: "rule X:" (a job starting: jobid,
    wildcards, log) and "Error in rule X:" (a job failing: jobid, log)."""
    header, fields = None, {}
    for line in output.splitlines() + [""]:
        f = _FIELD.match(line) if header else None
        if f:
            fields[f.group(1)] = f.group(2)
            continue
        if header:
            yield header, fields
        header, fields = None, {}
        if _ERROR.match(line) or _START.match(line):
            header = line.strip()


def parse_failures(output: str) -> list[FailedJob]:
    """The failed jobs in Snakemake's output: its "Error in rule X:" blocks (jobid, log), with the
    wildcards of the same jobid's "rule X:" block (Snakemake 9 prints them when the job starts)."""
    started: dict[str, dict[str, str]] = {}
    jobs: list[FailedJob] = []
    seen = set()
    for header, fields in _blocks(output):
        wc = {}
        for part in fields.get("wildcards", "").split(", "):
            if "=" in part:
                k, v = part.split("=", 1)
                wc[k.strip()] = v.strip()
        m = _ERROR.match(header)
        if m is None:
            if "jobid" in fields:
                started[fields["jobid"]] = wc
            continue
        jobid = fields.get("jobid")
        logs = [v for v in fields.get("log", "").split(" (check log")[0].split(", ") if v]
        key = (m.group(1), jobid, tuple(logs))
        if key in seen:
            continue
        seen.add(key)
        jobs.append(FailedJob(m.group(1), wc or dict(started.get(jobid, {})), logs))
    return jobs


def summary(jobs: list[FailedJob], workdir: str | Path = ".", tail: int = TAIL_LINES) -> str:
    """Text naming each failed job's subject, rule and log, with the log's last ``tail`` lines."""
    lines = [f"{len(jobs)} job(s) failed:"]
    for j in jobs:
        wc = ", ".join(f"{k}={v}" for k, v in j.wildcards.items())
        who = f"subject {j.subject}" if j.subject else "shared job"
        lines.append(f"- {who}: rule {j.rule}" + (f" ({wc})" if wc else "") + f", log {', '.join(j.logs) or '(none)'}")
        for lp in j.logs:
            p = Path(workdir) / lp
            if p.is_file():
                body = p.read_text(errors="replace").splitlines()[-tail:]
                lines += [f"    | {b}" for b in body]
    subjects = sorted({j.subject for j in jobs if j.subject})
    if subjects:
        lines.append(f"failed subjects: {', '.join(subjects)}")
    return "\n".join(lines)


def run(cmd: list[str], workdir: str | Path = ".") -> int:
    """Run ``cmd`` (Snakemake), echo its output, and print :func:`summary` of the failures when it fails."""
    if not cmd:
        raise ValueError("hairlib.pipeline.batch: no command given (usage: python -m hairlib.pipeline.batch snakemake ...)")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=workdir, bufsize=1)
    captured = []
    assert proc.stdout is not None
    for line in proc.stdout:
        sys.stdout.write(line)
        captured.append(line)
    rc = proc.wait()
    if rc != 0:
        jobs = parse_failures("".join(captured))
        print("\n" + (summary(jobs, workdir) if jobs else f"snakemake exited {rc} (no failed job reported: see above)"),
              file=sys.stderr)
    return rc


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:]))
