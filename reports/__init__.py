"""tiltlab.reports: analysis of run folders and the report writers."""
