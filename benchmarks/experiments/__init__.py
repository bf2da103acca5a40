"""The paper's simulation table as a package, one module per job.

- ``cells``: the protocol's constants, the methods, a cell, the settings, ``--only`` selection
- ``zoo``: RL Zoo's reading of the hyperparams files, the env pipeline, ``sb3_hybrid.fine_tune``, one torch thread
- ``store``: the locked, atomic result files (CSVs, models)
- ``evaluate``: seeded deterministic trials, the learning-curve callback, re-evaluation of committed models
- ``train``: one training or fine-tune cell
- ``plan``: the time constants, each cell's status and cost, the printed plan
- ``schedule``: running the plan's cells, one process and one lock each
- ``curves``, ``report``, ``figure``: the pages regenerated from the CSVs
- ``calibrate``: remeasuring the time constants
- ``cli``: the command line (``python -m benchmarks.experiments``, ``python benchmarks/paper_table.py``)
"""
