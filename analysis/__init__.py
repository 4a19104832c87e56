"""Statistics and the report (tables, figures) from the study database and benchmark results."""
