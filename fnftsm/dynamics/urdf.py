"""A linear-time pre-check of URDF files: well-formed XML, no entity declarations, what urdfdom hides.

Pinocchio's URDF parser (urdfdom) reports some errors on stderr and still returns a model: a NaN mass
becomes 0 kg. It also reads ``<mimic>`` tags without telling the caller which joints mimic which when
the model is built without mimic support. This module reads a URDF once with expat (no tree is built)
and records, for the checks of :mod:`fnftsm.dynamics.validity`:

- every top-level ``<joint>``: type, axis and ``<mimic>`` (leader, multiplier, offset),
- every ``<link>``'s ``<inertial>``: mass and the six inertia entries, as written.

Expat re-scans an unfinished token on every ``feed`` call, so feeding a file in fixed chunks is
quadratic in the size of its largest token (a 200 MB comment took 295 s with ``ElementTree.parse``).
The file is fed in chunks that double in size, which bounds the re-scanning by twice the file size.

Documents that declare XML entities (``<!ENTITY ...>``) are refused: URDFs never need them, and they
are the vehicle of entity-expansion ("billion laughs") and external-entity attacks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.parsers import expat

from fnftsm.errors import URDFError

#: First chunk size of the doubling feed [bytes].
FIRST_CHUNK = 1 << 16

_MOVING = {"revolute", "continuous", "prismatic"}
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


@dataclass
class JointInfo:
    """What a URDF says about one joint (strings as written, parsed where noted)."""

    name: str
    type: str
    axis: tuple[float, ...] | None = None
    mimic: tuple[str, float, float] | None = None  # (leader, multiplier, offset)


@dataclass
class LinkInertial:
    """A link's ``<inertial>``: mass [kg] and inertia entries [kg m^2] (NaN where unparsable)."""

    mass: float | None = None
    inertia: dict[str, float] = field(default_factory=dict)


@dataclass
class URDFScan:
    """Result of :func:`scan_urdf`."""

    path: str
    robot_name: str = ""
    joints: dict[str, JointInfo] = field(default_factory=dict)
    links: dict[str, LinkInertial] = field(default_factory=dict)

    @property
    def mimics(self) -> dict[str, str]:
        """{follower: leader} of the moving joints that carry a ``<mimic>``."""
        return {j.name: j.mimic[0] for j in self.joints.values() if j.mimic is not None and j.type in _MOVING}

    def mimic_of(self, name: str) -> tuple[str, float, float] | None:
        """(leader, multiplier, offset) of a follower joint, or None."""
        info = self.joints.get(name)
        return None if info is None else info.mimic


def _number(text: str | None, default: float = math.nan) -> float:
    if text is None:
        return default
    try:
        return float(text)
    except ValueError:
        return math.nan


def _vector(text: str | None) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        return tuple(float(x) for x in text.split())
    except ValueError:
        return (math.nan,)


class _Handler:
    def __init__(self, scan: URDFScan) -> None:
        self.scan = scan
        self.stack: list[str] = []
        self.joint: JointInfo | None = None
        self.link: LinkInertial | None = None

    def start(self, tag: str, attrs: dict[str, str]) -> None:
        depth = len(self.stack)
        parent = self.stack[-1] if self.stack else ""
        self.stack.append(tag)
        if depth == 0:
            if tag != "robot":
                hint = " (an SDF model: fnftsm reads URDF only)" if tag == "sdf" else ""
                raise URDFError(self.scan.path, f"the root element is <{tag}>, not <robot>{hint}; pass a URDF file")
            self.scan.robot_name = attrs.get("name", "")
        elif depth == 1 and tag == "joint":
            self.joint = JointInfo(attrs.get("name", ""), attrs.get("type", ""))
            self.scan.joints[self.joint.name] = self.joint
        elif depth == 1 and tag == "link":
            self.link = LinkInertial()
            self.scan.links[attrs.get("name", "")] = self.link
        elif depth == 2 and self.joint is not None and parent == "joint":
            if tag == "axis":
                self.joint.axis = _vector(attrs.get("xyz"))
            elif tag == "mimic":
                leader = attrs.get("joint", "")
                self.joint.mimic = (leader, _number(attrs.get("multiplier"), 1.0), _number(attrs.get("offset"), 0.0))
        elif depth == 3 and self.link is not None and parent == "inertial":
            if tag == "mass":
                self.link.mass = _number(attrs.get("value"))
            elif tag == "inertia":
                self.link.inertia = {k: _number(attrs.get(k), 0.0) for k in _INERTIA_KEYS}

    def end(self, tag: str) -> None:
        self.stack.pop()
        if len(self.stack) == 1:
            self.joint = None
            self.link = None


def _refuse_entities(*args: Any) -> None:
    raise _EntityDeclared(str(args[0]))


class _EntityDeclared(Exception):
    pass


def scan_urdf(path: str | Path) -> URDFScan:
    """Read a URDF once (linear time, constant memory besides its largest token) and record its joints and links.

    Raises:
        URDFError: malformed XML (expat's complaint with line and column), entity declarations,
            or a root element that is not ``<robot>``.
    """
    p = Path(path)
    scan = URDFScan(str(p))
    handler = _Handler(scan)
    parser = expat.ParserCreate()
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    parser.StartElementHandler = handler.start
    parser.EndElementHandler = handler.end
    parser.EntityDeclHandler = _refuse_entities
    chunk = FIRST_CHUNK
    try:
        with p.open("rb") as f:
            while True:
                data = f.read(chunk)
                parser.Parse(data, not data)
                if not data:
                    break
                chunk *= 2
    except _EntityDeclared as exc:
        raise URDFError(
            str(p),
            f"the document declares the XML entity {exc} (<!ENTITY>); fnftsm refuses entity declarations "
            "(entity-expansion and external-entity attacks); write the values out and remove the DOCTYPE",
        ) from None
    except expat.ExpatError as exc:
        raise URDFError(str(p), f"malformed XML: {expat.ErrorString(exc.code)}: line {exc.lineno}, column {exc.offset}") from exc
    except OSError as exc:
        raise URDFError(str(p), f"cannot read the file ({exc.strerror or exc}); check the path and its permissions") from exc
    return scan
