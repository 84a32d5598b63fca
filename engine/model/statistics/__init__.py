"""The statistics a verdict rests on, as pure functions: the χ² tail of a test of σ, the
group-sequential test of `stop_when_decided`, and how far a quantised output's rounding moves a mean."""
