"""Analysis of runs and scenarios: the physical bound, the motion quality, the comparison of the
estimates with ground truth, and figures written safely."""
