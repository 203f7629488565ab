"""meshcat without a server: importing it quietly, and a "window" that records its commands for a static page."""

from __future__ import annotations

from typing import Any


def import_meshcat() -> Any:
    """``meshcat`` (silencing the DeprecationWarning its server module raises on import with pyzmq >= 17)."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"meshcat\..*")
        warnings.filterwarnings("ignore", message=r".*zmq\.eventloop\.ioloop is deprecated.*")
        import meshcat
        import meshcat.servers.zmqserver  # noqa: F401
    return meshcat


class SceneRecorder:
    """A meshcat "window" that records commands (as meshcat's server does) instead of sending them.

    Keeps meshcat's scene tree (last object, properties and transform of each
    node) and packs it into commands for the static HTML.
    """

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.animation: bytes | None = None

    def send(self, command: Any) -> None:
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        kind = data["type"]
        path = [p for p in str(data.get("path", "")).split("/") if p]
        if kind == "set_animation":
            self.animation = packed
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()

    def commands(self) -> list[bytes]:
        """Packed commands in replay order: objects, properties, transforms, then the animation."""
        from meshcat.servers.tree import walk

        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out
