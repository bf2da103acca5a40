"""The sim-to-real table (the paper's Table II on the digital twin), ``python -m benchmarks.sim_to_real [flags]``.

Split by job: :mod:`.plan` (tasks, gaps, seeds, settings, cells), :mod:`.run` (one cell through the server path),
:mod:`.report` (page and figure), :mod:`.cli` (the command: selection, resume, jobs). How to run it:
docs/guide/sim_to_real.md.
"""
