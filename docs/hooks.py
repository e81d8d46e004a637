"""MkDocs hook: the Sphinx roles of gpdmp's docstrings as code (and links where they resolve).

The docstrings cross-reference with Sphinx roles (``:func:`~gpdmp.core.dmp.DMP```).
mkdocstrings renders them as ``:func:<code>~gpdmp.core.dmp.DMP</code>``; this hook
turns each into the code span (``DMP`` for a ``~`` reference) and, for a dotted
name, an optional cross-reference that mkdocs-autorefs links when the name is on a
page of the API reference and leaves as text otherwise.
"""

from __future__ import annotations

import re

_ROLE = re.compile(r":(?:func|class|meth|mod|attr|data|exc|obj|const):<code>(~?)([^<]+)</code>")


def _replace(m: re.Match[str]) -> str:
    tilde, target = m[1], m[2].strip()
    shown = target.rsplit(".", 1)[-1] if tilde else target
    shown = shown.removesuffix("()")
    ident = target.removesuffix("()")
    if ident.startswith("gpdmp."):
        return f'<autoref identifier="{ident}" optional><code>{shown}</code></autoref>'
    return f"<code>{shown}</code>"


def on_page_content(html: str, **kwargs: object) -> str:
    """The page's HTML with the roles replaced."""
    return _ROLE.sub(_replace, html)
