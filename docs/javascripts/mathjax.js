// MathJax settings: the math of the pages (pymdownx.arithmatex, generic mode) and of the
// notebooks (mkdocs-jupyter reuses this MathJax); nothing else on a page is typeset.
window.MathJax = {
  tex: {
    inlineMath: [["\\(", "\\)"], ["$", "$"]],
    displayMath: [["\\[", "\\]"], ["$$", "$$"]],
    processEscapes: true,
  },
  options: {ignoreHtmlClass: ".*|", processHtmlClass: "arithmatex|jupyter-wrapper"},
};
document$.subscribe(() => {
  MathJax.typesetPromise();
});
