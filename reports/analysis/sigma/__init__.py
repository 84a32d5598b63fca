"""σ tested by the run's own data where the noise model may be incomplete (docs/results.md): the
scatter of repeats and null differences, a linear drift from the windows' slopes, a quantised output."""
