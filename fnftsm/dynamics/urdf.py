"""A linear-time pre-check of URDF files, before Pinocchio's parser (urdfdom) reads them.

urdfdom reports malformed XML and invalid URDF itself (its messages are kept, see
:func:`fnftsm.dynamics.loading.load_robot`), so no second XML parser is run on the whole file: Python's
expat-based parsers re-scan an unfinished token on every 1 MiB chunk they pass to expat, which is
quadratic in the size of the largest token (``ElementTree.parse`` took 295 s on a 200 MB URDF with one
large comment, where urdfdom takes 0.8 s). Instead the raw bytes are searched once, in fixed-size
blocks (linear time, constant memory), for three markers:

- ``<!ENTITY``: a document that declares XML entities is refused. URDFs never need them, and they are
  the vehicle of entity-expansion ("billion laughs") and external-entity attacks;
- ``<mimic``: the file has mimic joints, whose relations are then read (:func:`mimic_relations`, only
  for such files) to learn which joint follows which;
- ``<sdf``: an SDF model, named in the error when urdfdom cannot read it.

The search is conservative: a marker inside a comment counts too (an ``<!ENTITY`` in a comment is
refused; a ``<mimic`` in a comment costs one extra parse and finds nothing).

The same pass bounds what urdfdom is handed: the file must be a regular file of at most
:data:`MAX_URDF_BYTES` (a FIFO or ``/dev/zero`` is refused, :func:`fnftsm._io.open_input`) with at most
:data:`MAX_URDF_LINKS` ``<link`` elements. urdfdom builds its tree recursively: a chain of 4,000 links
overflowed its 8 MiB stack and killed the process with a segmentation fault (measured with Pinocchio
4.1 at 3,000, 4,000 and 5,000 links), which no Python code can catch, so a long file is refused
before it is parsed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from fnftsm._io import open_input, read_input
from fnftsm.errors import FnftsmError, URDFError

#: Block size of the marker search [bytes].
BLOCK = 1 << 23

#: Largest URDF file read [bytes] (64 MiB; example-robot-data's largest, tiago_dual, is 211 kB:
#: meshes live in their own files).
MAX_URDF_BYTES = 64 * 2**20

#: Most ``<link`` elements a URDF may have (example-robot-data's largest, tiago_dual, has 130; urdfdom
#: crashed between 3,000 and 4,000 links in a chain, see the module docstring).
MAX_URDF_LINKS = 1000

ENTITY, MIMIC, SDF, LINK = b"<!ENTITY", b"<mimic", b"<sdf", b"<link"
_MARKERS = (ENTITY, MIMIC, SDF)


@dataclass
class URDFScan:
    """What the pre-check found in a URDF file.

    Attributes:
        path: the file.
        has_mimic: the bytes contain ``<mimic``.
        looks_like_sdf: the bytes contain ``<sdf``.
        mimic: {follower: (leader, multiplier, offset)}, filled by the loader for files with mimic joints.
    """

    path: str
    has_mimic: bool = False
    looks_like_sdf: bool = False
    mimic: dict[str, tuple[str, float, float]] = field(default_factory=dict)

    @property
    def mimics(self) -> dict[str, str]:
        """{follower: leader} of the mimic joints."""
        return {f: m[0] for f, m in self.mimic.items()}

    def mimic_of(self, name: str) -> tuple[str, float, float] | None:
        """(leader, multiplier, offset) of a follower joint, or None."""
        return self.mimic.get(name)


def _search(path: str | Path, markers: tuple[bytes, ...]) -> tuple[set[bytes], int]:
    """Which of ``markers`` occur in the file's bytes, and how many ``<link`` (one pass in blocks of :data:`BLOCK`)."""
    found: set[bytes] = set()
    links = 0
    overlap = max(len(m) for m in (*markers, LINK)) - 1
    tail = b""
    too_large = f"fnftsm loads URDFs of at most {MAX_URDF_BYTES // 2**20} MiB; keep meshes in their own files"
    with open_input(path, "URDF", limit=MAX_URDF_BYTES, too_large=too_large) as f:
        while block := f.read(BLOCK):
            window = tail + block
            found.update(m for m in markers if m not in found and m in window)
            # an occurrence wholly inside the tail was counted with the previous block
            links += window.count(LINK) - tail.count(LINK)
            tail = window[-overlap:]
    return found, links


def find_markers(path: str | Path, markers: tuple[bytes, ...] = _MARKERS) -> set[bytes]:
    """Which of ``markers`` occur in the file's bytes (one pass in blocks of :data:`BLOCK` bytes)."""
    return _search(path, markers)[0]


def scan_urdf(path: str | Path) -> URDFScan:
    """Pre-check a URDF file in linear time (see the module docstring).

    Raises:
        URDFError: the file declares XML entities, has more than :data:`MAX_URDF_LINKS` links, or cannot
            be read.
        InputFileError: the path is not a regular file, or holds more than :data:`MAX_URDF_BYTES`.
    """
    p = Path(path)
    try:
        found, links = _search(p, _MARKERS)
    except URDFError:
        raise
    except OSError as exc:
        if isinstance(exc, FnftsmError):
            raise
        raise URDFError(
            str(p), f"cannot read the file ({exc.strerror or exc}); check the path and its permissions"
        ) from exc
    if ENTITY in found:
        raise URDFError(
            str(p),
            "the document declares XML entities (<!ENTITY>); fnftsm refuses entity declarations (entity-expansion "
            "and external-entity attacks): write the values out and remove the DOCTYPE",
        )
    if links > MAX_URDF_LINKS:
        raise URDFError(
            str(p),
            f"it has {links} <link> elements, more than the {MAX_URDF_LINKS} fnftsm loads (urdfdom's recursive "
            "parser crashes on chains of a few thousand links); merge the links joined by fixed joints, or model "
            "fewer bodies",
        )
    return URDFScan(str(p), has_mimic=MIMIC in found, looks_like_sdf=SDF in found)


_COMMENT = re.compile(rb"<!--.*?-->", re.S)
_JOINT = re.compile(rb"<joint\b([^>]*?)(/?)>", re.S)
_MIMIC = re.compile(rb"<mimic\b([^>]*?)/?>", re.S)
_END_JOINT = re.compile(rb"</joint\s*>")
_ATTR = re.compile(rb"""([\w:.-]+)\s*=\s*(?:"([^"]*)"|'([^']*)')""")


def _attrs(text: bytes) -> dict[str, str]:
    return {
        m.group(1).decode(): (m.group(2) if m.group(2) is not None else m.group(3)).decode()
        for m in _ATTR.finditer(text)
    }


def _float(text: str | None, default: float) -> float:
    try:
        return default if text is None else float(text)
    except ValueError:
        return float("nan")


def mimic_relations(path: str | Path) -> dict[str, tuple[str, float, float]]:
    """{follower: (leader, multiplier, offset)} of the ``<joint>`` elements that carry a ``<mimic>``.

    Read with regular expressions over the bytes (comments removed first): linear time. Pinocchio's own
    mimic support (``buildModelFromUrdf(..., mimic=True)``) is not used for this because it refuses some
    valid URDFs ("The parent joint of the mimic joint is not in the kinematic tree", example-robot-data's
    ``alex_psyonic_hands``) and would parse the file a second time.
    """
    data = _COMMENT.sub(b"", read_input(path, "URDF", limit=MAX_URDF_BYTES))
    out: dict[str, tuple[str, float, float]] = {}
    pos = 0
    while True:
        start = _JOINT.search(data, pos)
        if start is None:
            return out
        pos = start.end()
        if start.group(2):  # <joint .../>: no children
            continue
        end = _END_JOINT.search(data, pos)
        stop = len(data) if end is None else end.start()
        body = data[pos:stop]
        mimic = _MIMIC.search(body)
        attrs = _attrs(start.group(1))
        if mimic is not None and "name" in attrs:
            m = _attrs(mimic.group(1))
            out[attrs["name"]] = (m.get("joint", "?"), _float(m.get("multiplier"), 1.0), _float(m.get("offset"), 0.0))
        pos = stop
