"""A self-contained report page of an evaluation run: ``report.html``.

The page holds the steady-state table beside the paper's, the comparison with the paper's
controller, every figure and video of the run (embedded as data URIs, so the one file can be
mailed or archived), the command, the seeds and the library versions. A small script marks in
``#load-status`` how many images and videos the browser loaded (the test reads it).
"""

from __future__ import annotations

import base64
import html
import platform
from collections.abc import Sequence
from pathlib import Path

from .records import Evaluation
from .reports import format_comparison, format_table

_MIME = {".png": "image/png", ".gif": "image/gif", ".mp4": "video/mp4"}
_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1200px; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; } td:nth-child(2) { text-align: left; }
figure { margin: 1.5em 0; } figcaption { font-size: 0.9em; color: #555; }
img, video { max-width: 100%; border: 1px solid #ddd; }
code { background: #f4f4f4; padding: 0.1em 0.3em; }
"""
_SCRIPT = """
function status() {
  const imgs = [...document.images];
  const vids = [...document.querySelectorAll('video')];
  const okImgs = imgs.filter(i => i.complete && i.naturalWidth > 0).length;
  const okVids = vids.filter(v => v.readyState >= 1).length;
  document.getElementById('load-status').textContent =
    `images ${okImgs}/${imgs.length} videos ${okVids}/${vids.length}`;
}
window.addEventListener('load', status);
document.querySelectorAll('video').forEach(v => v.addEventListener('loadedmetadata', status));
"""


def _markdown_table(text: str) -> str:
    """A markdown table (the reports' format) as an HTML table."""
    rows = [r.strip().strip("|").split("|") for r in text.strip().splitlines() if r.strip().startswith("|")]
    rows = [r for r in rows if not all(set(c.strip()) <= set("-:") for c in r)]
    if not rows:
        return ""
    head = "".join(f"<th>{html.escape(c.strip())}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c.strip())}</td>" for c in r) + "</tr>" for r in rows[1:])
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _embedded(path: Path) -> str:
    mime = _MIME.get(path.suffix.lower())
    if mime is None:
        raise ValueError(f"cannot embed {str(path)!r}: only {sorted(_MIME)}")
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    src = f"data:{mime};base64,{data}"
    caption = html.escape(path.stem.replace("_", " "))
    if mime.startswith("video"):
        media = f'<video controls muted loop preload="metadata" src="{src}"></video>'
    else:
        media = f'<img alt="{caption}" src="{src}">'
    return f"<figure>{media}<figcaption>{caption}</figcaption></figure>"


def write_report(
    out_dir: str | Path,
    evaluations: Sequence[Evaluation],
    command: str,
    media: Sequence[str | Path] = (),
    title: str = "delfly-gym evaluation",
    notes: Sequence[str] = (),
) -> Path:
    """Write ``report.html`` into ``out_dir``: the tables of ``evaluations``, the ``notes``
    (lines of further figures: step responses, throttle creep), the ``media`` (PNG, GIF and
    MP4 files, embedded), the command, seeds and versions. Returns its path."""
    import gymnasium
    import mujoco
    import numpy

    from .. import __version__

    out = Path(out_dir)
    parts = [f"<h1>{html.escape(title)}</h1>"]
    s = evaluations[0].settings if evaluations else {}
    parts.append(
        f"<p>Command: <code>{html.escape(command)}</code><br>"
        f"Seeds {s.get('seed', '?')}..{s.get('seed', 0) + s.get('episodes', 1) - 1} per tunnel speed, "
        f"{s.get('settle_s', '?')} s settling, {s.get('duration_s', '?')} s scored; "
        f"env arguments {html.escape(str(s.get('env_kwargs', {})))}.<br>"
        f"delfly-gym {__version__}, Python {platform.python_version()}, numpy {numpy.__version__}, "
        f"MuJoCo {mujoco.__version__}, Gymnasium {gymnasium.__version__}.</p>"
    )
    if evaluations:
        has_reference = any(e.name == "paper cascade" for e in evaluations)
        parts.append("<h2>Steady state, beside the paper's table</h2>")
        parts.append(_markdown_table(format_table(evaluations, check_calibration=has_reference)))
        if has_reference and len(evaluations) > 1:
            parts.append("<h2>PIV-ready share against the paper's cascade</h2>")
            parts.append(_markdown_table(format_comparison(evaluations)))
    if isinstance(notes, str) or not all(isinstance(n, str) for n in notes):
        raise ValueError(f"notes must be a sequence of strings, got {notes!r}")
    if notes:
        parts.append("<h2>Step responses and throttle creep</h2><ul>")
        parts.extend(f"<li>{html.escape(n)}</li>" for n in notes)
        parts.append("</ul>")
    files = [Path(m) for m in media]
    if files:
        parts.append("<h2>Figures and videos</h2>")
        parts.extend(_embedded(f) for f in files)
    parts.append('<p id="load-status">loading</p>')
    page = (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{_STYLE}</style></head><body>{''.join(parts)}<script>{_SCRIPT}</script></body></html>"
    )
    path = out / "report.html"
    part = path.with_name(path.name + ".part")
    part.write_text(page, encoding="utf-8")
    part.replace(path)
    return path
