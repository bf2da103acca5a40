"""Sphinx configuration of the sb3-hybrid docs (``sphinx-build -W -b html docs docs/_build/html``)."""

from __future__ import annotations

import importlib.metadata
import os
import sys

# The checkout's packages, when the docs are built from a source tree without an install.
sys.path.insert(0, os.path.abspath(".."))

project = "sb3-hybrid"
author = "sb3-hybrid contributors"
copyright = "2026, sb3-hybrid contributors"
try:
    release = importlib.metadata.version("sb3-hybrid")
except importlib.metadata.PackageNotFoundError:
    release = "unknown"
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
myst_heading_anchors = 3
# GitHub-relative links from the Markdown pages (README, examples/, results/) are not Sphinx documents.
suppress_warnings = ["myst.xref_missing"]

autodoc_member_order = "bysource"
autodoc_typehints = "description"
# Gymnasium's own docstrings (Env.step, Env.reset) are not reST: document what this project writes.
autodoc_inherit_docstrings = False
autodoc_default_options = {"members": True, "show-inheritance": True}
# The docs build without network: no intersphinx inventories are fetched.
nitpicky = False

html_theme = "sphinx_rtd_theme"
html_static_path = ["_static"]
html_title = f"sb3-hybrid {release}"
