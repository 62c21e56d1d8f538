"""Configuration: scenarios (what a run does), the plausibility ranges of their values, dotted names."""
