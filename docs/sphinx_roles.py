"""mkdocs hook (``hooks`` in mkdocs.yml): the docstrings' Sphinx roles as a reader should see them.

adgt's docstrings are numpydoc with Sphinx roles (:math:`x`, :func:`f`, :class:`C`, ...), which
mkdocstrings writes out literally, as ":math:" before the code. On every built page this turns
:math:`...` and the ``.. math::`` directive into the markup pymdownx.arithmatex gives a formula,
so that KaTeX typesets them like the pages' own (docs/javascripts/katex.js), and drops the other
roles' prefixes, keeping the code.
"""

from __future__ import annotations

import re
from typing import Any

#: :math:`x` after Markdown: the role's name before the code span holding the formula.
MATH = re.compile(r":math:<code>(.*?)</code>", re.S)
#: ``.. math::`` with the formula on the next, indented lines: Markdown made them a code block.
MATH_BLOCK = re.compile(r'<p>\.\. math::</p>\s*<div class="highlight"><pre>(?:<span></span>)?'
                        r"<code>(.*?)</code></pre></div>", re.S)
#: ``.. math:: formula`` on the directive's line (and the lines after): one paragraph.
MATH_PARAGRAPH = re.compile(r"<p>\.\. math::\s+(.+?)</p>", re.S)
TAG = re.compile(r"<[^>]+>")
#: The cross-reference roles of the docstrings, before their code span.
ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|obj|exc|const):(?=<code>)")


def on_page_content(html: str, **kwargs: Any) -> str:
    """The page's HTML with its Sphinx roles rendered (the mkdocs event ``page_content``)."""
    def display(m: re.Match[str]) -> str:
        return rf'<div class="arithmatex">\[{TAG.sub("", m.group(1)).strip()}\]</div>'

    html = MATH_PARAGRAPH.sub(display, MATH_BLOCK.sub(display, html))
    html = MATH.sub(lambda m: rf'<span class="arithmatex">\({m.group(1)}\)</span>', html)
    return ROLE.sub("", html)
