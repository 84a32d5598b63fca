"""A resolution plan's model (`tiltlab plan`, docs/planning.md): its ladder of rungs and poses,
its dwells and repeats, and its operating characteristic, as pure functions."""
