"""tiltlab.reports.analysis: numbers from a run folder: samples, windows, σ, verdicts, the bracket, the Allan deviation, result.json's record."""
