"""Benchmarks and experiments of sb3-hybrid (not shipped in the wheel).

Run them from the repository root as modules, ``python -m benchmarks.<name>`` (``python -m
benchmarks.experiments`` for the paper table), so that the ``benchmarks`` package is importable. The paper
table also keeps its file form, ``python benchmarks/paper_table.py``.
"""
