"""Sphinx configuration: Markdown pages (MyST, through myst-nb, which also executes the
tutorial), the furo theme, autodoc with NumPy-style docstrings. Build:
``sphinx-build -W --keep-going -b html docs docs/_build/html``."""

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))

project = "mjhop"
author = "mjhop contributors"
copyright = "mjhop contributors, MIT license"

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "jsontable",
]

# The tutorial (docs/tutorial.md, a MyST notebook) runs top to bottom on every build, in a
# temporary folder, and an error in a cell fails the build. Its shell cells call the console
# scripts of the Python that builds the docs.
nb_execution_mode = "force"
nb_execution_in_temp = True
nb_execution_timeout = 120
nb_execution_raise_on_error = True
os.environ["PATH"] = str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", "")
os.environ.setdefault("MUJOCO_GL", "egl")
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
# the optional rl extra (mjhop.env.sb3): documented without it installed
autodoc_mock_imports = ["stable_baselines3"]
# A dataclass field documented by its ``#:`` comment and in the class's Attributes section is
# one object: napoleon renders Attributes as fields of the class, not as objects of their own.
napoleon_use_ivar = True


def _literal_bars(app, what, name, obj, options, lines):  # noqa: ANN001, ARG001
    """The docstrings write |mu|, |f_t| / f_n as in the paper: plain bars, not reST
    substitution references."""
    lines[:] = [line.replace("|", "\\|") for line in lines]


def setup(app):  # noqa: ANN001
    app.connect("autodoc-process-docstring", _literal_bars)

html_theme = "furo"
html_title = "mjhop"
