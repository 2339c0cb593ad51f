"""Recording replays into one standalone HTML file, without a Meshcat server.

meshcat-python 0.3.2's ``Visualizer.static_html()`` asks a running ZMQ server for the scene
(``ViewerWindow.get_scene``), so recording through it would start a server subprocess for every
file. :class:`RecordingWindow` is a drop-in window that keeps the scene tree in this process,
with the server's semantics (``set_object`` replaces an object and its properties,
``delete("/")`` clears everything, the animation hangs on the root), and renders it the way the
server does: meshcat's ``viewer/dist/main.min.js`` inlined in a ``<script>`` element, followed by
the scene commands. So ``meshcat.Visualizer(window=RecordingWindow()).static_html()`` works with
no server, no browser and no network, and the file plays offline.

Two deliberate differences from the server's page: commands are decoded synchronously in order
(the server's page issues one ``fetch("data:...")`` per command, whose promises resolve in no
guaranteed order), and the page carries a legend and a JSON description of the replay
(``<script id="fnftsm-replay-info">``).
"""

from __future__ import annotations

import base64
import html
import math
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fnftsm._io import atomic_write
from fnftsm._limits import memory_limit
from fnftsm._validation import html_target, size_limits
from fnftsm.dynamics import RobotModel
from fnftsm.dynamics import visual as vz
from fnftsm.errors import FnftsmError, ParameterError, ResourceLimitError
from fnftsm.replay.resample import frame_count
from fnftsm.replay.scene import BYTES_PER_NODE_FRAME, ReplayScene, ReplaySizeWarning, _hex
from fnftsm.result import Result

__all__ = ["DEFAULT_HARD_MAX_BYTES", "DEFAULT_MAX_BYTES", "RecordingWindow", "record_replay", "viewer_js_path"]

#: Soft size limit of a replay file [bytes]: past it the animation is decimated (fewer frames).
DEFAULT_MAX_BYTES = 64 * 2**20
#: Memory of the poses of one animated node at one frame while they are computed [bytes]: a position (3
#: float64), a rotation matrix (9) and its quaternion twice (4 + 4), as ``visual.geometry_poses`` builds them.
_POSE_BYTES_PER_NODE_FRAME = 8 * 20
#: Hard size limit [bytes]: past it recording is refused unless ``force=True``. Browsers cannot
#: load pages much larger (V8's longest string is about 512 MiB).
DEFAULT_HARD_MAX_BYTES = 256 * 2**20


def viewer_js_path() -> Path:
    """Path of meshcat's bundled viewer (``main.min.js``), inlined into every replay.

    Raises:
        FnftsmError: the installed meshcat has no bundled viewer.
    """
    meshcat = vz.import_meshcat()
    path = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"
    if not path.is_file():
        raise FnftsmError(
            f"meshcat's viewer bundle is missing ({path}); reinstall meshcat: pip install --force-reinstall "
            "'meshcat>=0.3.2,<0.4'"
        )
    return path


class RecordingWindow:
    """A meshcat window that records the scene in this process instead of sending it to a server.

    Use it as ``meshcat.Visualizer(window=RecordingWindow())``; ``static_html()`` then renders the
    recorded scene. Commands are packed with msgpack as the server would receive them, floats in
    single precision (enough for display: 0.1 µm at 1 m, and half the bytes).

    Args:
        title: the page title.

    Attributes:
        sent: number of commands received.
        info_json: JSON text embedded as ``<script type="application/json" id="fnftsm-replay-info">``.
        legend: (label, "#rrggbb", detail) rows shown in the page's legend.
        camera_target: orbit target of the camera in three.js coordinates, or None for the origin.
    """

    def __init__(self, title: str = "fnftsm replay") -> None:
        from meshcat.servers.tree import SceneTree

        self._scene_tree = SceneTree
        self.tree = SceneTree()
        self.title = title
        self.sent = 0
        self.info_json = "{}"
        self.legend: list[tuple[str, str, str]] = []
        self.camera_target: list[float] | None = None
        self.web_url = None
        self.zmq_url = None
        #: Meshes drawn once per page: mesh key -> (scene path, how it was drawn); see :meth:`clone_object`.
        self.shared_meshes: dict[Any, tuple[str, str]] = {}
        self._clones: dict[str, tuple[list[str], list[str], list[float] | None]] = {}

    def clone_object(self, source: str, target: str, rgba: Sequence[float] | None = None) -> None:
        """Draw at ``target`` a copy of the object already drawn at ``source``, sharing its mesh in the page.

        The page sends the mesh once; its script clones the three.js object (geometry shared), with its
        own materials replaced by ``rgba`` (r, g, b, opacity in [0, 1]) when given. A live Meshcat
        server has no such command: :func:`fnftsm.dynamics.visual.load_geometry` uses it only where the
        window offers it.
        """
        src = [p for p in source.split("/") if p]
        dst = [p for p in target.split("/") if p]
        self.sent += 1
        from meshcat.servers.tree import find_node

        node = find_node(self.tree, dst)
        node.object = None
        node.properties = []
        self._clones["/".join(dst)] = (src, dst, None if rgba is None else [float(c) for c in rgba])

    # ----------------------------------------------------------- the window protocol
    def send(self, command: Any) -> None:
        """Record one meshcat command (set_object, set_transform, set_property, set_animation, delete)."""
        import umsgpack
        from meshcat.servers.tree import find_node

        data = command.lower()
        kind = data["type"]
        packed = umsgpack.packb(data, force_float_precision="single")
        path = [p for p in str(data.get("path", "")).split("/") if p]
        self.sent += 1
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
            self._clones.pop("/".join(path), None)
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = self._scene_tree()
            prefix = "/".join(path)
            self._clones = {k: v for k, v in self._clones.items() if prefix and not (k + "/").startswith(prefix + "/")}
            self.shared_meshes = {
                k: v for k, v in self.shared_meshes.items() if prefix and not v[0].strip("/").startswith(prefix)
            }
        else:
            raise FnftsmError(f"the recorder cannot record meshcat command {kind!r}")

    def get_scene(self) -> str:
        """The standalone HTML page of the recorded scene (what ``Visualizer.static_html()`` returns)."""
        return self.render()

    def get_image(self) -> Any:
        """Refuse: capturing an image needs a connected browser (meshcat's would block forever)."""
        raise FnftsmError(
            "image capture needs a browser connected to a live Meshcat server; a recording has none. "
            "Open the recorded HTML file in a browser and use its 'save_image' control instead"
        )

    def wait(self) -> str:
        """Refuse: there is no server to wait on."""
        raise FnftsmError("a recording has no server and no browser to wait for")

    def request_web_url(self) -> str:
        """Refuse: a recording has no URL until it is written to a file."""
        raise FnftsmError("a recording has no web URL; write it with static_html() and open the file")

    def close(self) -> None:
        """Nothing to close (no server, no socket)."""

    # ----------------------------------------------------------- rendering
    def _commands(self) -> list[bytes]:
        from meshcat.servers.tree import walk

        out: list[bytes] = []
        animations: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        # Animations last: their targets then exist with their final objects.
        return out + self._clone_entries() + animations

    def _clone_entries(self) -> list[bytes]:
        import json

        return [json.dumps({"clone": [s, d], "rgba": c}).encode() for s, d, c in self._clones.values()]

    def payload_bytes(self) -> int:
        """Size of the recorded commands once base64-encoded in the page [bytes]."""
        return sum(4 * math.ceil(len(c) / 3) + 3 for c in self._commands())

    def render(self) -> str:
        """The HTML page: meshcat's viewer inlined, then the commands, the legend and the info."""
        js = viewer_js_path().read_text(encoding="utf-8")
        commands = ",\n".join(
            c.decode() if c.startswith(b'{"clone"') else f'"{base64.b64encode(c).decode("ascii")}"'
            for c in self._commands()
        )
        legend = "".join(
            f'<div class="row"><span class="swatch" style="background:{html.escape(color)}"></span>'
            f'<b>{html.escape(label)}</b> <span class="detail">{html.escape(detail)}</span></div>'
            for label, color, detail in self.legend
        )
        target = ""
        if self.camera_target is not None:
            x, y, z = (float(c) for c in self.camera_target)
            target = f"viewer.controls.target.set({x!r}, {y!r}, {z!r}); viewer.controls.update(); viewer.set_dirty();"
        return _PAGE.format(
            title=html.escape(self.title),
            mainminjs=js,
            commands=commands,
            info=self.info_json,
            legend=legend,
            legend_display="block" if self.legend else "none",
            target=target,
        )


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#fnftsm-legend {{ display: {legend_display}; position: absolute; left: 8px; bottom: 8px; padding: 6px 10px;
  background: rgba(255, 255, 255, 0.85); border-radius: 4px; font: 13px sans-serif; color: #222; }}
#fnftsm-legend .row {{ margin: 2px 0; }}
#fnftsm-legend .swatch {{ display: inline-block; width: 12px; height: 12px; margin-right: 6px;
  vertical-align: -1px; border: 1px solid #555; }}
#fnftsm-legend .detail {{ color: #555; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="fnftsm-legend">{legend}</div>
<script type="application/json" id="fnftsm-replay-info">{info}</script>
<script>
{mainminjs}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  function decode(text) {{
    var bin = atob(text), bytes = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return bytes;
  }}
  var commands = [
{commands}
  ];
  function clone(c) {{
    var THREE = MeshCat.THREE;
    var obj = viewer.scene_tree.find(c.clone[0].concat(["<object>"])).object.clone();
    if (c.rgba) {{
      obj.traverse(function (m) {{
        if (m.isMesh) m.material = new THREE.MeshPhongMaterial({{color: new THREE.Color(c.rgba[0], c.rgba[1],
          c.rgba[2]), opacity: c.rgba[3], transparent: c.rgba[3] < 1}});
      }});
    }}
    viewer.set_object(c.clone[1], obj);
  }}
  for (var i = 0; i < commands.length; i++) {{
    try {{
      if (typeof commands[i] === "string") viewer.handle_command_bytearray(decode(commands[i]));
      else clone(commands[i]);
    }} catch (err) {{
      console.error("fnftsm replay: scene command " + i + " failed:", err);
    }}
    commands[i] = null;
  }}
  {target}
}})();
</script>
</body>
</html>
"""


# ------------------------------------------------------------------ record_replay


def _check_positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{name} = {value!r} must be a finite number > 0")
    return float(value)


def _mb(n: float) -> str:
    return f"{n / 2**20:.1f} MiB"


def record_replay(
    results: Result | Sequence[Result],
    path: str | os.PathLike[str],
    *,
    fps: float = 30,
    robots: RobotModel | Sequence[RobotModel | None] | None = None,
    labels: Sequence[str] | None = None,
    colors: Sequence[Any] | None = None,
    show_reference: bool = True,
    reference_style: str = "ghost",
    spacing: float | None = None,
    ee_frame: str | None = None,
    autoplay: bool = True,
    max_bytes: int = DEFAULT_MAX_BYTES,
    hard_max_bytes: int = DEFAULT_HARD_MAX_BYTES,
    force: bool = False,
) -> Path:
    """Record results into one standalone HTML replay (Meshcat viewer, plays offline).

    The robot follows the simulated q(t) and, with ``show_reference``, a translucent ghost (or an
    end-effector marker) follows q_ref(t) along a line tracing the reference end-effector path.
    Several results share one replay and one clock, side by side along x (see
    :class:`~fnftsm.replay.scene.ReplayScene`), each in its own colour (ghost, marker, trail
    and legend; DAE meshes of the simulated robot keep their own colours).

    Frames lie on a uniform grid ``t0 + k / fps``; configurations are interpolated on the
    configuration manifold between samples. Recording needs no Meshcat server, no browser and
    no network. The file is written atomically through :mod:`fnftsm._io` (a temporary file in the
    same directory, fsynced, then renamed), so an interrupted, refused or failed recording (full
    disk) never leaves a partial file at ``path`` nor a temporary beside it.

    Size guard: when the estimated file exceeds ``max_bytes``, the animation is decimated to the
    highest frame rate that fits and a :class:`~fnftsm.replay.ReplaySizeWarning` says so; when
    the file would exceed ``hard_max_bytes``, recording is refused. ``force=True`` records at
    ``fps`` whatever the size (warning past ``max_bytes``).

    Args:
        results: one result or several.
        path: output file; ``.html`` is appended unless the name ends with ``.html`` or ``.htm``.
            Missing parent directories are created.
        fps: frame rate of the animation [1/s].
        robots: None to rebuild robots from ``metadata["robot_spec"]``, one robot for all
            results, or one per result (None entries rebuilt).
        labels: display names, one per result.
        colors: colours, one per result ("#rrggbb", 0xRRGGBB or (r, g, b) in [0, 1]).
        show_reference: draw the reference.
        reference_style: ``"ghost"`` or ``"markers"``.
        spacing: distance between results along x [m]; default 2.2 times the largest reach.
        ee_frame: frame for markers and trails; default each robot's last frame.
        autoplay: start playing when the page opens.
        max_bytes: soft size limit [bytes].
        hard_max_bytes: hard size limit [bytes], >= ``max_bytes``.
        force: ignore both limits.

    Returns:
        The path written.

    Raises:
        ParameterError: bad arguments, a robot that cannot be rebuilt (pass ``robots=``), or a
            file that would exceed ``hard_max_bytes``.
    """
    fps = _check_positive("fps", fps)
    max_bytes, hard_max_bytes = size_limits(max_bytes, hard_max_bytes)
    out = html_target(path)
    if out.exists() and out.is_dir():
        raise ParameterError(f"path {os.fspath(out)!r} is a directory; pass a file name such as replay.html")

    meshcat = vz.import_meshcat()
    scene = ReplayScene(
        results,
        robots=robots,
        labels=labels,
        colors=colors,
        show_reference=show_reference,
        reference_style=reference_style,
        spacing=spacing,
        ee_frame=ee_frame,
    )
    window = RecordingWindow(title="fnftsm replay: " + ", ".join(e.label for e in scene.entries))
    vis = meshcat.Visualizer(window=window)
    scene.load(vis)

    static_bytes = window.payload_bytes() + viewer_js_path().stat().st_size + 8192
    per_frame = BYTES_PER_NODE_FRAME * scene.animated_nodes
    n_frames = frame_count(scene.duration, fps)
    estimate = static_bytes + per_frame * n_frames
    used_fps = fps
    what = f"{len(scene.entries)} result(s) × {scene.duration:.6g} s at {fps:g} fps"
    if force:  # no size limit, but the memory bound holds: the poses, the packed keys and the page sit in memory
        need = static_bytes + n_frames * scene.animated_nodes * (_POSE_BYTES_PER_NODE_FRAME + 4 * BYTES_PER_NODE_FRAME)
        limit = memory_limit()
        if need > limit:
            raise ResourceLimitError(
                f"a forced replay of {len(scene.entries)} result(s) × {scene.duration:.6g} s at {fps:g} fps "
                f"({n_frames:,} frames)",
                need,
                limit,
                "Pass a lower fps (e.g. 30), a shorter time window (Result.slice_time), or drop force "
                "to let the replay be decimated.",
            )
    if estimate > max_bytes and not force:
        budget = max_bytes - static_bytes
        fit = int(budget // per_frame) if per_frame and budget > 0 else 0
        if fit >= 2 and scene.duration > 0:
            used_fps = min(fps, (fit - 1) / scene.duration)
            warnings.warn(
                f"the replay of {what} would take about {_mb(estimate)} (> max_bytes = {_mb(max_bytes)}); "
                f"the animation is decimated to {used_fps:.3g} fps to fit. Pass a lower fps, a shorter time "
                "window (Result.slice_time), fewer results, a larger max_bytes, or force=True to keep "
                f"{fps:g} fps",
                ReplaySizeWarning,
                stacklevel=2,
            )
    n_frames = scene.animate(vis, used_fps, play=autoplay)

    window.info_json = scene.info_json(used_fps, n_frames)
    window.legend = [
        (e.label, _hex(e.color), _legend_detail(e.robot.name, e.result, e.reference_kind)) for e in scene.entries
    ]
    window.camera_target = scene.camera_target()
    page = vis.static_html().encode("utf-8")
    size = len(page)
    if size > hard_max_bytes and not force:
        raise ParameterError(
            f"the replay of {what} would be {_mb(size)} (> hard_max_bytes = {_mb(hard_max_bytes)}, "
            f"of which {_mb(static_bytes)} meshes and viewer); nothing was written. Pass fewer results, "
            "a shorter time window (Result.slice_time), robots loaded with lighter meshes, a larger "
            "hard_max_bytes, or force=True"
        )
    if size > max_bytes:
        warnings.warn(
            f"the replay of {what} is {_mb(size)} (> max_bytes = {_mb(max_bytes)})"
            + (" (forced)" if force else "; its meshes and viewer alone take " + _mb(static_bytes)),
            ReplaySizeWarning,
            stacklevel=2,
        )
    atomic_write(out, page)
    return out


def _legend_detail(robot: str, result: Result, reference_kind: str) -> str:
    metadata = result.metadata
    parts = [robot]
    if metadata.get("controller"):
        parts.append(str(metadata["controller"]))
    if metadata.get("status") == "diverged":
        parts.append("diverged")
    if reference_kind.startswith("ghost"):
        parts.append("translucent: reference")
    elif reference_kind == "marker":
        parts.append("sphere: reference end effector")
    if reference_kind:
        parts.append("line: reference path")
    if result.follows_tool_path:
        parts.append("dark line: target tool path, coloured line: the tool's trace")
    return " · ".join(parts)
