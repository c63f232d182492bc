"""The run report: figures (hairlib.report.figures) and the batch tables (hairlib.report.tables)."""
