"""Trees as text and as pictures, each node with its status.

:func:`ascii_tree` is py_trees' own display (with statuses and feedback);
:func:`svg_tree` is a small SVG renderer of our own (Graphviz is not needed): a tidy
top-down layout (leaves side by side, each parent centred over its children), one box per
node coloured by its status, the composite's kind as a symbol.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

import py_trees

__all__ = ["STATUS_COLOURS", "ascii_tree", "svg_tree", "write_svg"]

Behaviour = py_trees.behaviour.Behaviour
Status = py_trees.common.Status

STATUS_COLOURS: dict[str, str] = {
    "SUCCESS": "#8fd18f",
    "FAILURE": "#ef8a8a",
    "RUNNING": "#f5d76e",
    "INVALID": "#e4e4e4",
}
"""Fill colour of a node by status name."""

_BOX_W, _BOX_H, _GAP_X, _GAP_Y, _CHAR_W = 150.0, 34.0, 14.0, 40.0, 6.4


def ascii_tree(root: Behaviour) -> str:
    """py_trees' ASCII display of the tree with every node's status and feedback."""
    return str(py_trees.display.ascii_tree(root, show_status=True))


def _kind(node: Behaviour) -> str:
    if isinstance(node, py_trees.composites.Sequence):
        return "→"
    if isinstance(node, py_trees.composites.Selector):
        return "?"
    if isinstance(node, py_trees.composites.Parallel):
        return "⇉"
    if isinstance(node, py_trees.decorators.Decorator):
        return "◇"
    return ""


@dataclass
class _Placed:
    node: Behaviour
    x: float
    y: float
    children: list[_Placed]


def _layout(node: Behaviour, depth: int, next_leaf: list[float]) -> _Placed:
    y = depth * (_BOX_H + _GAP_Y)
    kids = [_layout(c, depth + 1, next_leaf) for c in node.children]
    if kids:
        x = (kids[0].x + kids[-1].x) / 2.0
    else:
        x = next_leaf[0]
        next_leaf[0] += _BOX_W + _GAP_X
    return _Placed(node, x, y, kids)


def _label(text: str, width: float) -> str:
    room = max(4, int(width / _CHAR_W))
    return text if len(text) <= room else text[:room - 1] + "…"


def svg_tree(root: Behaviour, title: str | None = None) -> str:
    """The tree as an SVG document (a string): boxes coloured by status
    (:data:`STATUS_COLOURS`), edges from parent to children, the feedback message as
    each box's tooltip."""
    placed = _layout(root, 0, [0.0])
    nodes: list[_Placed] = []
    stack = [placed]
    while stack:
        p = stack.pop()
        nodes.append(p)
        stack.extend(reversed(p.children))
    top = 30.0 if title else 8.0
    width = max(p.x for p in nodes) + _BOX_W + 16.0
    height = max(p.y for p in nodes) + _BOX_H + top + 8.0
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0f}" height="{height:.0f}" '
        f'viewBox="0 0 {width:.0f} {height:.0f}" font-family="sans-serif" font-size="11">',
        f'<rect width="{width:.0f}" height="{height:.0f}" fill="white"/>',
    ]
    if title:
        out.append(f'<text x="8" y="18" font-size="14">{escape(title)}</text>')
    ox, oy = 8.0, top
    for p in nodes:
        for c in p.children:
            out.append(
                f'<line x1="{ox + p.x + _BOX_W / 2:.1f}" y1="{oy + p.y + _BOX_H:.1f}" '
                f'x2="{ox + c.x + _BOX_W / 2:.1f}" y2="{oy + c.y:.1f}" stroke="#777"/>')
    for p in nodes:
        status = p.node.status.name
        fill = STATUS_COLOURS.get(status, "#ffffff")
        kind = _kind(p.node)
        label = _label((kind + " " if kind else "") + p.node.name, _BOX_W - 8)
        tip = f"{p.node.name} [{status}] {p.node.feedback_message}"
        rx = 2 if kind in ("", "◇") else 8
        out.append(
            f'<g class="node" data-status="{status}"><title>{escape(tip)}</title>'
            f'<rect x="{ox + p.x:.1f}" y="{oy + p.y:.1f}" width="{_BOX_W:.0f}" '
            f'height="{_BOX_H:.0f}" rx="{rx}" fill="{fill}" stroke="#333"/>'
            f'<text x="{ox + p.x + _BOX_W / 2:.1f}" y="{oy + p.y + 14:.1f}" '
            f'text-anchor="middle">{escape(label)}</text>'
            f'<text x="{ox + p.x + _BOX_W / 2:.1f}" y="{oy + p.y + 27:.1f}" '
            f'text-anchor="middle" font-size="9" fill="#333">{status.lower()}</text></g>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def write_svg(root: Behaviour, path: str | Path, title: str | None = None) -> Path:
    """Write :func:`svg_tree` to ``path``; returns the path."""
    target = Path(path)
    target.write_text(svg_tree(root, title), encoding="utf-8")
    return target
