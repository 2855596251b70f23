"""Sphinx configuration of the scara-gym docs site.

Sphinx with myst-parser (Markdown pages), furo (the theme) and autodoc/napoleon (the API from the
docstrings): the stack of Gymnasium and python-control, the two libraries this project sits between, so their
users meet the same site. Build: ``sphinx-build -W -b html docs docs/_build/html`` (warnings are errors).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent / "_ext"))

project = "scara-gym"
author = "the scara-gym authors"
copyright = "2026, the scara-gym authors"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "scara_pages",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_inherit_docstrings = False  # the envs inherit Gymnasium's long step/reset docstrings otherwise
autodoc_default_options = {"members": True, "show-inheritance": True}
napoleon_google_docstring = True
napoleon_numpy_docstring = True

# toctree entries for pages that other parts of the project add: dropped while no page matches them
scara_optional_pages = ["stability/index", "stability/*", "sim-to-real", "export", "*"]

html_theme = "furo"
html_static_path = ["_static"]
html_css_files = ["scara.css"]  # code blocks wrap their long lines (see the file)
html_title = "scara-gym"
