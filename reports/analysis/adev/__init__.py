"""tiltlab.reports.analysis.adev: the overlapping Allan deviation of a hold read in blocks, and series drawn from a noise model for the Allan fit's bootstrap."""
