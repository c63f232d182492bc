"""One entry function per workflow rule, one module per stage (``scene``, ``preprocess``, ``prior``,
``evaluate``, and the reconstruction stages as they land). ``workflow/scripts/*.py`` unpack
Snakemake's objects and call exactly one of these; the command line (``hairlib.cli``) calls the same
functions. Each rule's code fingerprint is the import closure of its module
(:func:`hairlib.provenance.module_hash`), so this package imports nothing itself."""
