"""The CI lint check (.ci/lint.py): parsing of `snakemake --lint` output and the allow-list."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

SAMPLE = """Lints for snakefile /x/workflow/rules/common.smk:
    * Mixed rules and functions in same snakefile.:
      Small one-liner functions used only once should be defined as lambda expressions.

Lints for rule baseline (line 4, /x/workflow/rules/evaluate.smk):
    * Specify a conda environment or container for each rule.:
      This way, the used software for each specific step is documented.
    * Param code is a prefix of input or output file but hardcoded.:
      If this is meant to represent a file path, use input.
"""


def _lint():
    spec = importlib.util.spec_from_file_location("ci_lint", ROOT / ".ci" / "lint.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_parse_and_allow_list():
    lint = _lint()
    found = lint.parse(SAMPLE)
    assert found == [("snakefile /x/workflow/rules/common.smk", "Mixed rules and functions in same snakefile"),
                     ("rule baseline", "Specify a conda environment or container for each rule"),
                     ("rule baseline", "Param code is a prefix of input or output file but hardcoded")]
    allow = lint.allowed()
    verdicts = [lint.is_allowed(s, t, allow) for s, t in found]
    assert verdicts == [True, True, False]  # an unlisted lint fails CI
    assert not lint.is_allowed("snakefile /x/Snakefile", "Mixed rules and functions in same snakefile", allow)
