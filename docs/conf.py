"""Sphinx configuration: Markdown pages (myst-parser), the furo theme, autodoc with NumPy-style
docstrings. Build: ``sphinx-build -W --keep-going -b html docs docs/_build/html``."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))

project = "mjhop"
author = "mjhop contributors"
copyright = "mjhop contributors, MIT license"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "jsontable",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
# The JSON and PNG results stay beside the pages; they are data and images, not sources.
exclude_patterns = ["_build", "**/*.json", "**/*.png", "**/*.gif", "README.md"]

myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

napoleon_google_docstring = False
napoleon_numpy_docstring = True
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "description"

html_theme = "furo"
html_title = "mjhop"
