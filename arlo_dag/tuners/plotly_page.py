"""HTML pages of Plotly figures that share one copy of plotly.js.

Every page written here loads Plotly either from ``plotly.min.js`` next to it (written once per
directory from the installed ``plotly`` package: ``plotly_js='file'``, the default, opens offline) or
from Plotly's CDN (``plotly_js='cdn'``, the version of the installed package); plotly.js is never
embedded in a page (it is 4.8 MB).

A page also carries a few lines of script that catch its own errors (a script that throws, or
``plotly.min.js`` that cannot be loaded): they are shown in a red box at the top of the page and
counted in ``<html data-script-errors="N">``, so that a headless browser's dumped DOM says whether
the page ran cleanly (see ``tests/tuners/test_report.py``).
"""

import html
import os
from typing import Any

from arlo_dag.core.errors import ArloValueError

__all__ = ["PLOTLY_JS_FILE", "PLOTLY_JS_MODES", "check_plotly_js", "ensure_plotly_js", "plotly_script_tag",
           "figure_div", "note_html", "write_page"]

PLOTLY_JS_FILE = "plotly.min.js"
PLOTLY_JS_MODES = ("file", "cdn")

# first thing in <head>: records window errors and failed script loads in the page itself
_ERROR_CATCHER = """<script>
(function () {
  var n = 0;
  function show(text) {
    n += 1;
    document.documentElement.setAttribute("data-script-errors", String(n));
    var box = document.getElementById("arlo-script-errors");
    if (!box) {
      box = document.createElement("pre");
      box.id = "arlo-script-errors";
      box.style.cssText = "color:#a00;background:#fee;border:1px solid #a00;padding:6px;white-space:pre-wrap";
      (document.body || document.documentElement).insertBefore(box, (document.body || document.documentElement).firstChild);
    }
    box.textContent += "script error: " + text + "\\n";
  }
  window.addEventListener("error", function (e) {
    var t = e.target;
    if (t && t !== window && t.tagName === "SCRIPT") { show("could not load " + (t.src || "a script")); return; }
    show((e.message || "error") + (e.filename ? " (" + e.filename + ":" + e.lineno + ")" : ""));
  }, true);
  window.addEventListener("unhandledrejection", function (e) { show("unhandled rejection: " + e.reason); });
  document.documentElement.setAttribute("data-script-errors", "0");
})();
</script>"""

_STYLE = """<style>
body { font-family: sans-serif; margin: 1.5em; max-width: 1200px; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table.kv td { padding: 2px 10px 2px 0; vertical-align: top; } table.kv td:first-child { color: #555; }
p.note { color: #555; font-style: italic; }
</style>"""


def check_plotly_js(plotly_js: str, owner: str = "write_report") -> str:
    """Return ``plotly_js`` when it is ``'file'`` or ``'cdn'``.

    Args:
        plotly_js (str): the mode to check.
        owner (str, 'write_report'): the function named in the error.

    Raises:
        ArloValueError: any other value.
    """
    if plotly_js not in PLOTLY_JS_MODES:
        raise ArloValueError(f"{owner}(): 'plotly_js' must be one of {list(PLOTLY_JS_MODES)} ('file': one shared "
                             f"{PLOTLY_JS_FILE} next to the page; 'cdn': Plotly's CDN), not {plotly_js!r}.")
    return plotly_js


def ensure_plotly_js(directory: str) -> str:
    """Write ``plotly.min.js`` (the installed plotly package's) into ``directory`` unless it is already
    there with the same content; atomically. Returns its path."""
    import plotly.offline

    js = plotly.offline.get_plotlyjs().encode("utf-8")
    path = os.path.join(directory, PLOTLY_JS_FILE)
    if os.path.exists(path) and os.path.getsize(path) == len(js):
        with open(path, "rb") as fh:
            if fh.read(200) == js[:200]:  # same size and same version banner: the same file
                return path
    os.makedirs(directory, exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as fh:
        fh.write(js)
    os.replace(tmp, path)
    return path


def plotly_script_tag(directory: str, plotly_js: str = "file") -> str:
    """The ``<script>`` that loads Plotly for a page in ``directory`` (writing ``plotly.min.js`` there
    for ``plotly_js='file'``, the default; ``'cdn'``: from cdn.plot.ly).

    Raises:
        ArloValueError: a bad ``plotly_js``.
    """
    check_plotly_js(plotly_js, "plotly_script_tag")
    if plotly_js == "file":
        ensure_plotly_js(directory)
        return f'<script src="{PLOTLY_JS_FILE}" charset="utf-8"></script>'
    import plotly.offline

    version = plotly.offline.get_plotlyjs_version()
    return f'<script src="https://cdn.plot.ly/plotly-{version}.min.js" charset="utf-8"></script>'


def figure_div(fig: Any, div_id: str) -> str:
    """The ``<div>`` and the drawing script of one figure (no plotly.js)."""
    return fig.to_html(full_html=False, include_plotlyjs=False, div_id=div_id, config={"responsive": True})


def note_html(text: Any) -> str:
    """A note paragraph (escaped)."""
    return f'<p class="note">{html.escape(str(text))}</p>'


def write_page(path: str, title: str, body_parts: list[str], plotly_js: str = "file") -> str:
    """Write an HTML page of ``body_parts`` (HTML strings) that loads Plotly once (see the module).

    Args:
        path (str): the file to write (its directory gets ``plotly.min.js`` for ``plotly_js='file'``).
        title (str): the page title (escaped).
        body_parts (list[str]): HTML fragments, in order (from :func:`figure_div`, :func:`note_html`...).
        plotly_js (str, 'file'): ``'file'`` or ``'cdn'``.

    Returns:
        str: ``path``.

    Raises:
        ArloValueError: a bad ``plotly_js``.
    """
    directory = os.path.dirname(os.path.abspath(path))
    tag = plotly_script_tag(directory, plotly_js)
    page = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">', _ERROR_CATCHER,
            f"<title>{html.escape(title)}</title>", _STYLE, tag, "</head>", "<body>", *body_parts, "</body>", "</html>"]
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write("\n".join(page) + "\n")
    os.replace(tmp, path)
    return path
