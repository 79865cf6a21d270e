"""Sphinx configuration of the predictive-control documentation.

Built in CI with warnings as errors: ``sphinx-build -W --keep-going -b html docs OUT``
(``pip install ".[docs]"``). Pages are Markdown (MyST); the API reference is generated
from the Google-style docstrings (autodoc + napoleon).
"""

from __future__ import annotations

import predictive_control

project = "predictive-control"
author = "predictive-control developers"
release = version = predictive_control.__version__
copyright = "predictive-control developers"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "**/.ipynb_checkpoints"]
root_doc = "index"

# Google docstrings; attributes as fields of their class (a dataclass's fields are not
# documented twice), the class docstring only (the constructors take the attributes).
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
napoleon_use_rtype = False
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_class_signature = "separated"
autodoc_typehints = "signature"
autoclass_content = "class"
add_module_names = False
python_use_unqualified_type_names = True

myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

html_theme = "furo"
html_title = f"predictive-control {release}"


def _escape_bars(line: str) -> str:
    """``line`` with each ``|`` outside inline literals escaped.

    The docstrings write absolute values and norms as in the paper, ``|E_r|``, which rST
    reads as a substitution reference; escaped, they render as written and the docstrings
    stay plain text for ``help()``.
    """
    parts = line.split("``")
    for i in range(0, len(parts), 2):  # even parts are outside ``...``
        parts[i] = parts[i].replace("\\|", "|").replace("|", "\\|")
    return "``".join(parts)


def _process_docstring(app, what, name, obj, options, lines: list[str]) -> None:
    lines[:] = [_escape_bars(line) for line in lines]


def setup(app) -> None:
    app.connect("autodoc-process-docstring", _process_docstring)
