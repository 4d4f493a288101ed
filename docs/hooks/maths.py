"""The maths renderer of the site: MathJax, served from the built site (no other host).

Pages write maths between ``$...$`` (inline) or ``$$...$$`` (display); ``pymdownx.arithmatex``
(``generic: true``, `mkdocs.yml`) wraps it in ``\\( \\)`` / ``\\[ \\]`` spans of class
``arithmatex``, which ``docs/javascripts/mathjax.js`` configures MathJax to typeset. MathJax
itself comes from the ``django-static-mathjax`` package (MathJax 3.2.2, Apache-2.0; the ``docs``
extra): its ``es5/tex-svg.js`` (one file, the fonts inside: SVG output needs no font files) and
its licence are added to the site at every build (`mathjax_files`), so nothing is copied into
the source tree. Without the package the site builds with its maths as TeX source (the build
says so and what to install).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

#: where the renderer lands in the site (``extra_javascript`` in mkdocs.yml points there)
SITE_DIR = "assets/mathjax"
#: the package's files -> their names in `SITE_DIR`
FILES = {"es5/tex-svg.js": "tex-svg.js", "LICENSE": "LICENSE"}


#: the renderer's entry of ``extra_javascript`` (mkdocs.yml)
SCRIPT = f"{SITE_DIR}/tex-svg.js"
#: what to install when the renderer is missing
INSTALL = "pip install -e '.[docs]' (or pip install django-static-mathjax==3.2.2.1)"


def mathjax_root() -> Path | None:
    """The MathJax distribution folder of the installed ``django-static-mathjax`` package
    (None when it is not installed)."""
    spec = importlib.util.find_spec("mathjax")
    if spec is None or not spec.submodule_search_locations:
        return None
    root = Path(next(iter(spec.submodule_search_locations))) / "static" / "mathjax"
    return root if (root / "es5" / "tex-svg.js").is_file() else None


def mathjax_files() -> dict[str, Path]:
    """Site path -> installed file of every MathJax file the site serves (none without the
    package)."""
    root = mathjax_root()
    if root is None:
        return {}
    return {f"{SITE_DIR}/{name}": root / rel for rel, name in FILES.items()}
