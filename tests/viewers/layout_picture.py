"""A picture of a Foxglove layout (``layout.json`` of a foxglove export): its split tree drawn to scale, each panel
with its type, title and the topics it shows. The Foxglove app itself is a web service this machine cannot reach,
so this is how docs/VIEW.md shows the layout.

    python -m tests.viewers.layout_picture OUT/layout.json picture.png
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

Box = tuple[float, float, float, float]  # x, y (top), width, height in [0, 1]


def panels(node: dict[str, Any], box: Box = (0.0, 0.0, 1.0, 1.0)) -> list[tuple[Box, dict[str, Any]]]:
    """(box, panel) for every panel of the layout content ``node``, placed by the split proportions."""
    if node.get("type") == "panel":
        return [(box, node)]
    x, y, w, h = box
    items = node.get("items", [])
    total = sum(float(i.get("proportion", 1)) for i in items) or 1.0
    out = []
    at = 0.0
    for item in items:
        share = float(item.get("proportion", 1)) / total
        if node.get("direction") == "row":
            sub = (x + at * w, y, share * w, h)
        else:
            sub = (x, y + at * h, w, share * h)
        out += panels(item["content"], sub)
        at += share
    return out


def topics(panel: dict[str, Any]) -> list[str]:
    """The topics (and message paths) a panel's config names."""
    found: list[str] = []

    def walk(v: Any) -> None:
        if isinstance(v, dict):
            for k, x in v.items():
                if isinstance(k, str) and k.startswith("/"):
                    found.append(k)
                walk(x)
        elif isinstance(v, list):
            for x in v:
                walk(x)
        elif isinstance(v, str) and v.startswith("/"):
            found.append(v)

    walk(panel.get("config", {}))
    return list(dict.fromkeys(found))


def draw(layout: dict[str, Any], out_png: Path, *, width_in: float = 14.0, height_in: float = 8.0) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    colors = {"Image": "#dbe9f6", "ThreeDee": "#e2f0d9", "Plot": "#fbe5d6"}
    fig, ax = plt.subplots(figsize=(width_in, height_in))
    for (x, y, w, h), panel in panels(layout["content"]):
        kind = panel.get("panelType", "?")
        ax.add_patch(
            Rectangle(
                (x + 0.004, 1 - y - h + 0.004),
                w - 0.008,
                h - 0.008,
                facecolor=colors.get(kind, "#eee"),
                edgecolor="#555",
                lw=1.2,
            )
        )
        ax.text(x + 0.012, 1 - y - 0.03, f"{kind}: {panel.get('title', '')}", fontsize=11, weight="bold", va="top")
        ax.text(x + 0.012, 1 - y - 0.075, "\n".join(topics(panel)), fontsize=8.5, va="top", family="monospace")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.axis("off")
    ax.set_title("Foxglove layout of `huron-data export --format foxglove` (layout.json)", fontsize=12)
    out_png = Path(out_png)
    fig.savefig(out_png, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return out_png


if __name__ == "__main__":
    print(draw(json.loads(Path(sys.argv[1]).read_text()), Path(sys.argv[2])))
