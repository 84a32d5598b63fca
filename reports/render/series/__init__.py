"""A time series drawn from blocks of its span: read in blocks and smoothed as read, reduced to the
page's min/max envelope, and the scale's percentiles found in narrowing passes."""
