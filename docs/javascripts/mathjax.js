// MathJax configuration for pymdownx.arithmatex (generic mode): \( \) inline, \[ \] display.
// Typesets the arithmatex spans and the navigation/table-of-contents entries (headings with formulas).
window.MathJax = {
  tex: {
    inlineMath: [["\\(", "\\)"]],
    displayMath: [["\\[", "\\]"]],
    processEscapes: true,
    processEnvironments: true
  },
  options: {
    ignoreHtmlClass: ".*|",
    processHtmlClass: "arithmatex|md-ellipsis"
  }
};

document$.subscribe(() => {
  MathJax.typesetPromise();
});
