// Typesets the formulas that pymdownx.arithmatex (generic mode) marks, with the KaTeX copy in
// docs/assets/katex/ (nothing is fetched from outside the site): inline spans hold \( ... \),
// display blocks \[ ... \]. A formula KaTeX cannot parse is left as written and reported on the
// console as an error, which the site's browser test (tests/test_docs_site.py) fails on.
"use strict";

function typesetFormulas(root) {
  for (const el of root.querySelectorAll(".arithmatex")) {
    const source = el.textContent.trim();
    const display = source.startsWith("\\[");
    const tex = source.slice(2, -2);
    try {
      katex.render(tex, el, { displayMode: display, throwOnError: true });
    } catch (err) {
      console.error(`KaTeX could not typeset ${source}: ${err.message}`);
    }
  }
}

// material's document$ emits once per page load (and again on instant navigation)
document$.subscribe(() => typesetFormulas(document.body));
