"""Baseline checks behind the records in results/baselines/: the scripted policies' success rates and the
exploratory SAC runs. Each prints its result lines; the .txt files beside the data hold what they printed."""
