"""A meshcat window that records the scene in memory: static pages with no server.

``meshcat.Visualizer(window=SceneRecorder())`` accepts every drawing command a live viewer
accepts (``set_object``, ``set_transform``, ``set_property``, ``set_animation``,
``delete``) but sends nothing over ZeroMQ: it keeps the scene tree exactly as the meshcat
server does, and :meth:`SceneRecorder.get_scene` (called by ``Visualizer.static_html()``)
packs it into the same self-contained HTML page the server would return. No port, no
subprocess, no browser and no display are needed, so pages can be written in tests and CI.

Floats are packed in single precision (what three.js uses anyway), which halves the size
of animations in the page.
"""

from __future__ import annotations

import os
from typing import Any

import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk
from meshcat.servers.zmqserver import VIEWER_ROOT, create_command

_PAGE = """<!DOCTYPE html>
<html>
    <head> <meta charset=utf-8> <title>{title}</title> </head>
    <body>
        <div id="meshcat-pane">
        </div>
        <script>
            {mainminjs}
        </script>
        <script>
            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
            {commands}
        </script>
         <style>
            body {{margin: 0; }}
            #meshcat-pane {{
                width: 100vw;
                height: 100vh;
                overflow: hidden;
            }}
        </style>
        <script id="embedded-json"></script>
    </body>
</html>
"""


class SceneRecorder:
    """Stand-in for ``meshcat.visualizer.ViewerWindow`` that only records the scene.

    Args:
        title: Title of the static page.
    """

    web_url = "(no server: scene recorded in memory)"

    def __init__(self, title: str = "MeshCat") -> None:
        self.title = title
        self.tree = SceneTree()
        self.n_commands = 0

    def send(self, command: Any) -> None:
        """Record one meshcat command (an object with ``lower()``), as the server does."""
        data = command.lower()
        kind = data["type"]
        path = [p for p in data.get("path", "").split("/") if p]
        packed = umsgpack.packb(data, force_float_precision="single")
        self.n_commands += 1
        if kind == "delete":
            if not path:
                self.tree = SceneTree()
                return
            parent = find_node(self.tree, path[:-1])
            parent.pop(path[-1], None)
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        else:
            raise ValueError(f"meshcat command {kind!r} cannot be recorded")

    def get_scene(self) -> str:
        """The self-contained HTML page of the recorded scene (viewer code embedded)."""
        commands = []
        for node in walk(self.tree):
            if node.object is not None:
                commands.append(create_command(node.object))
            commands.extend(create_command(p) for p in node.properties)
            if node.transform is not None:
                commands.append(create_command(node.transform))
            if node.animation is not None:
                commands.append(create_command(node.animation))
        with open(os.path.join(VIEWER_ROOT, "main.min.js"), encoding="utf-8") as f:
            mainminjs = f.read()
        return _PAGE.format(title=self.title, mainminjs=mainminjs, commands="".join(commands))

    def get_image(self) -> None:
        """Not available: a recorder has no browser to render the scene."""
        raise RuntimeError(
            "a recorded scene has no browser to take an image from; write the page with "
            "static_html() and screenshot it with a headless browser"
        )

    def open(self) -> SceneRecorder:
        """Nothing to open (kept for interface compatibility)."""
        return self

    def close(self) -> None:
        """Nothing to close."""
