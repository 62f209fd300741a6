"""KUKA RSI codec: parse the robot's ``<Rob>`` datagram, encode the ``<Sen>`` reply (pure, no sockets).

The robot sends one ``<Rob Type="KUKA">`` document per interpolation cycle; its children follow the
SEND list of the robot's RSI_EthernetConfig.xml and vary in order, number and precision, so they are
read by element name. The reply carries the correction as attributes of one element (``<RKorr X=..
Y=.. Z=.. A=.. B=.. C=../>`` by default), any extra RECEIVE elements, and the packet's IPOC text,
echoed byte for byte. Units on the wire: mm and degrees (A about z, B about y, C about x).

Hostile input is refused, never expanded: no DTD, no entity declaration, no external reference
(defusedxml), a size cap before parsing, and no element nested below the children of ``<Rob>``.
The parser never looks up a codec by a name the datagram gives: a packet is 8-bit text (UTF-8, or
US-ASCII / ISO-8859-1 when its declaration says so), and any other declared encoding is refused.
The parsers raise nothing but :class:`RsiError`, whose ``kind`` names the class of the fault.
"""

from __future__ import annotations

import math
import pyexpat
import re
from dataclasses import dataclass
from xml.etree.ElementTree import ParseError, TreeBuilder
from xml.sax.saxutils import escape, quoteattr

from defusedxml import DefusedXmlException, DTDForbidden, EntitiesForbidden, ExternalReferenceForbidden
from defusedxml.ElementTree import DefusedXMLParser, fromstring

from core.units import MM_PER_M  # RSI speaks mm and degrees

M_PER_MM = 1.0 / MM_PER_M

MAX_PACKET_BYTES = 32 * 1024
"""Longest <Rob> document we parse; real ones with large SEND lists stay near 1-2 KiB."""
RECV_BUFFER_BYTES = 64 * 1024
"""Receive buffer: larger than any UDP payload, so a datagram is never silently truncated."""
MAX_CHILDREN = 512
"""More children of <Rob> than any SEND list can produce (RSI has at most 64 channels plus DEF_ values)."""
MAX_IPOC_DIGITS = 18
"""An IPOC longer than this cannot be a controller's millisecond clock (and would overflow int64)."""

CART_KEYS: tuple[str, ...] = ("X", "Y", "Z", "A", "B", "C")
"""Attribute names of a Cartesian frame on the wire: mm, mm, mm, deg (about z), deg (y), deg (x)."""

ACCEPTED_ENCODINGS = frozenset({"UTF-8", "US-ASCII", "ISO-8859-1"})
"""Encodings a <Rob> declaration may name (expat's own 8-bit codecs; no Python codec is ever looked up)."""
_WIDE_BOMS = (b"\x00\x00\xfe\xff", b"\xff\xfe", b"\xfe\xff")  # UTF-32/UTF-16 byte order marks
_DECL_ENCODING = re.compile(
    rb"^(?:\xef\xbb\xbf)?<\?xml[ \t\r\n][^>]{0,200}?encoding[ \t\r\n]*=[ \t\r\n]*"
    rb"""(?:"([^"]{0,64})"|'([^']{0,64})')"""
)

_XML_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

# Classes of malformed datagrams (RsiError.kind), counted apart in robot_gw's health.
SIZE = "size"  # empty, or over the byte cap
ENCODING = "encoding"  # a declared encoding or byte order mark we do not read
XML = "xml"  # not well-formed XML
FORBIDDEN = "forbidden"  # DTD, entity declaration, external reference
STRUCTURE = "structure"  # root not <Rob>, nesting, too many children
IPOC_KIND = "ipoc"  # no IPOC, two, or not a non-negative integer of at most 18 digits
BODY = "body"  # readable IPOC but no RIst, a bad number, a bad Delay
MALFORMED_KINDS: tuple[str, ...] = (SIZE, ENCODING, XML, FORBIDDEN, STRUCTURE, IPOC_KIND, BODY)


class RsiError(ValueError):
    """A datagram that is not a usable <Rob> document. ``ipoc`` is its IPOC text if that was readable;
    ``kind`` is one of MALFORMED_KINDS."""

    def __init__(self, reason: str, ipoc: str | None = None, kind: str = BODY) -> None:
        super().__init__(reason)
        self.reason = reason
        self.ipoc = ipoc
        self.kind = kind


@dataclass(slots=True)
class RobPacket:
    """One parsed <Rob> packet, still in wire units (mm, deg)."""

    ipoc: str  # the IPOC text exactly as received (digits), echoed in the reply
    ipoc_value: int
    rist: tuple[float, float, float, float, float, float]  # X Y Z mm, A B C deg
    delay: int = 0  # <Delay D=..>: the robot's count of late replies (0 if not sent)
    rsol: tuple[float, ...] | None = None  # the robot's set-point, if sent
    has_delay: bool = False  # the packet carried <Delay>: the late count above is the robot's own


def _frame(attrs: dict[str, str], what: str, ipoc: str) -> tuple[float, float, float, float, float, float]:
    """X Y Z A B C attributes of one element as finite floats, or RsiError naming the bad one."""
    get = attrs.get
    out = []
    for key in CART_KEYS:
        text = get(key)
        if text is None:
            raise RsiError(f"{what} has no attribute {key}", ipoc)
        # ASCII and no underscore: float() alone would also take '1_0' and non-ASCII digits ('١').
        if not text.isascii() or "_" in text:
            raise RsiError(f"{what}.{key} is not a number: {text[:32]!r}", ipoc)
        try:
            v = float(text)
        except ValueError:
            raise RsiError(f"{what}.{key} is not a number: {text[:32]!r}", ipoc) from None
        if not math.isfinite(v):
            raise RsiError(f"{what}.{key} is not finite: {text[:32]!r}", ipoc)
        out.append(v)
    return (out[0], out[1], out[2], out[3], out[4], out[5])


class _RobReader:
    """Collects what parse_rob needs while expat streams one document (one object per datagram)."""

    __slots__ = ("children", "declared", "delay", "depth", "in_ipoc", "ipoc", "ipoc_count", "rist", "root",
                 "rsol")

    def __init__(self) -> None:
        self.depth = 0
        self.ipoc: list[str] = []
        self.ipoc_count = 0
        self.in_ipoc = False
        self.rist: dict[str, str] | None = None
        self.rsol: dict[str, str] | None = None
        self.delay: dict[str, str] | None = None
        self.children = 0
        self.root = ""
        self.declared: str | None = None  # the encoding the XML declaration names, if any

    def xml_decl(self, version: str | None, encoding: str | None, standalone: int) -> None:
        self.declared = encoding

    def start(self, name: str, attrs: dict[str, str]) -> None:
        depth = self.depth = self.depth + 1
        if depth == 1:
            self.root = name
            if name != "Rob":
                raise RsiError(f"root element is <{name[:32]}>, not <Rob>", kind=STRUCTURE)
            return
        if depth > 2:
            raise RsiError(f"<{name[:32]}> nested below a child of <Rob> (refused)", kind=STRUCTURE)
        self.children += 1
        if self.children > MAX_CHILDREN:
            raise RsiError(f"more than {MAX_CHILDREN} elements in <Rob>", kind=STRUCTURE)
        if name == "IPOC":
            self.ipoc_count += 1
            self.in_ipoc = True
        elif name == "RIst":
            self.rist = attrs
        elif name == "RSol":
            self.rsol = attrs
        elif name == "Delay":
            self.delay = attrs

    def end(self, name: str) -> None:
        self.depth -= 1
        self.in_ipoc = False

    def text(self, data: str) -> None:
        if self.in_ipoc:
            self.ipoc.append(data)


def _forbid_dtd(name: str, sysid: object, pubid: object, has_internal_subset: object) -> None:
    raise DTDForbidden(name, sysid, pubid)


def _forbid_entity(name: str, *rest: object) -> None:
    raise EntitiesForbidden(name, None, None, None, None, None)


def _forbid_external(context: object, base: object, sysid: object, pubid: object) -> None:
    raise ExternalReferenceForbidden(context, base, sysid, pubid)


def _precheck(data: bytes, max_bytes: int) -> str:
    """Size and byte-order checks before any parsing; returns the encoding expat is told to use.

    expat is always given the encoding (UTF-8 unless the declaration names US-ASCII or ISO-8859-1),
    so it never consults the declaration and never asks Python for a codec by a name from the wire
    (``encoding='bogus'`` raised LookupError, ``'rot13'``, ``'zlib'`` and ``'hex'`` likewise).
    """
    if len(data) > max_bytes:
        raise RsiError(f"datagram of {len(data)} bytes exceeds the {max_bytes} byte cap", kind=SIZE)
    if not data:
        raise RsiError("empty datagram", kind=SIZE)
    if data.startswith(_WIDE_BOMS):
        raise RsiError("UTF-16/UTF-32 byte order mark (RSI packets are 8-bit text)", kind=ENCODING)
    m = _DECL_ENCODING.match(data)
    if m is not None:
        name = (m.group(1) if m.group(1) is not None else m.group(2)).decode("latin-1").upper()
        if name in ACCEPTED_ENCODINGS:
            return name
    return "UTF-8"


def parse_rob(data: bytes, max_bytes: int = MAX_PACKET_BYTES) -> RobPacket:
    """Parse one <Rob> datagram by element name; raises RsiError (with the IPOC if it was readable).

    A bare expat parser with defusedxml's guards installed (any DTD, entity declaration or external
    reference raises; parameter entities are never parsed), because defusedxml's ElementTree path
    runs the pure-Python tree builder, three times slower on a cold cache. :func:`parse_rob_reference`
    is that defusedxml path; the tests check that both accept and refuse the same documents.
    """
    encoding = _precheck(data, max_bytes)
    r = _RobReader()
    p = pyexpat.ParserCreate(encoding)
    p.SetParamEntityParsing(pyexpat.XML_PARAM_ENTITY_PARSING_NEVER)
    p.StartDoctypeDeclHandler = _forbid_dtd
    p.EntityDeclHandler = _forbid_entity
    p.UnparsedEntityDeclHandler = _forbid_entity
    p.ExternalEntityRefHandler = _forbid_external
    p.XmlDeclHandler = r.xml_decl
    p.buffer_text = True
    p.StartElementHandler = r.start
    p.EndElementHandler = r.end
    p.CharacterDataHandler = r.text
    try:
        p.Parse(data, True)
    except RsiError:
        raise
    except pyexpat.ExpatError as exc:
        raise RsiError(f"not well-formed XML: {exc}", kind=XML) from None
    except DefusedXmlException as exc:
        raise RsiError(f"forbidden XML: {exc}", kind=FORBIDDEN) from None
    except (LookupError, ValueError, UnicodeError, RecursionError, MemoryError) as exc:
        raise RsiError(f"unreadable XML: {type(exc).__name__}: {str(exc)[:80]}", kind=XML) from None
    return _packet(r.ipoc_count, "".join(r.ipoc), r.rist, r.rsol, r.delay, r.declared)


def _packet(ipoc_count: int, ipoc_raw: str, rist: dict | None, rsol: dict | None,
            delay_attrs: dict | None, declared: str | None) -> RobPacket:
    """Validate what either parser found into a RobPacket (shared, so both judge alike)."""
    if ipoc_count == 0:
        raise RsiError("no <IPOC>", kind=IPOC_KIND)
    if ipoc_count > 1:
        raise RsiError("more than one <IPOC>", kind=IPOC_KIND)
    ipoc = ipoc_raw.strip()
    if not ipoc or len(ipoc) > MAX_IPOC_DIGITS or not ipoc.isascii() or not ipoc.isdigit():
        raise RsiError(f"<IPOC> is not a non-negative integer of at most {MAX_IPOC_DIGITS} digits: "
                       f"{ipoc[:32]!r}", kind=IPOC_KIND)
    # From here on the IPOC is known: the caller can still answer (a hold, or its braking ramp).
    if declared is not None and declared.upper() not in ACCEPTED_ENCODINGS:
        raise RsiError(f"declared encoding {declared[:32]!r} is not one of "
                       f"{', '.join(sorted(ACCEPTED_ENCODINGS))}", ipoc, kind=ENCODING)
    if rist is None:
        raise RsiError("no <RIst>", ipoc)
    pose = _frame(rist, "RIst", ipoc)
    sol = _frame(rsol, "RSol", ipoc) if rsol is not None else None
    delay = 0
    if delay_attrs is not None:
        d = delay_attrs.get("D", "0").strip()
        if not d.isascii() or not d.isdigit() or len(d) > MAX_IPOC_DIGITS:
            raise RsiError(f"<Delay D> is not a count: {d[:32]!r}", ipoc)
        delay = int(d)
    return RobPacket(ipoc=ipoc, ipoc_value=int(ipoc), rist=pose, delay=delay, rsol=sol,
                     has_delay=delay_attrs is not None)


def parse_rob_reference(data: bytes, max_bytes: int = MAX_PACKET_BYTES) -> RobPacket:
    """The same contract as :func:`parse_rob`, through defusedxml.ElementTree (slower; for tests)."""
    encoding = _precheck(data, max_bytes)
    declared: list[str | None] = [None]

    def xml_decl(version: str | None, enc: str | None, standalone: int) -> None:
        declared[0] = enc

    parser = DefusedXMLParser(target=TreeBuilder(), encoding=encoding, forbid_dtd=True,
                              forbid_entities=True, forbid_external=True)
    parser.parser.XmlDeclHandler = xml_decl  # the pure-Python XMLParser's pyexpat object
    try:
        parser.feed(data)
        root = parser.close()
    except (ParseError, DefusedXmlException) as exc:
        raise RsiError(f"not well-formed or forbidden XML: {exc}",
                       kind=FORBIDDEN if isinstance(exc, DefusedXmlException) else XML) from None
    except (LookupError, ValueError, UnicodeError, RecursionError, MemoryError) as exc:
        raise RsiError(f"unreadable XML: {type(exc).__name__}: {str(exc)[:80]}", kind=XML) from None
    if root.tag != "Rob":
        raise RsiError(f"root element is <{str(root.tag)[:32]}>, not <Rob>", kind=STRUCTURE)
    if len(root) > MAX_CHILDREN:
        raise RsiError(f"more than {MAX_CHILDREN} elements in <Rob>", kind=STRUCTURE)
    found: dict[str, dict] = {}
    ipocs = []
    for child in root:
        if len(child):
            raise RsiError(f"<{str(child.tag)[:32]}> nested below a child of <Rob> (refused)",
                           kind=STRUCTURE)
        if child.tag == "IPOC":
            ipocs.append(child.text or "")
        elif child.tag in ("RIst", "RSol", "Delay"):
            found[child.tag] = dict(child.attrib)
    return _packet(len(ipocs), ipocs[0] if ipocs else "", found.get("RIst"), found.get("RSol"),
                   found.get("Delay"), declared[0])


def check_tag(name: str, what: str = "tag") -> str:
    """An XML element or attribute name we are willing to write, or ValueError."""
    if not _XML_NAME.match(name):
        raise ValueError(f"{what} {name!r} is not a plain XML name")
    return name


def render_extra(tag: str, text: str | None = None, attributes: dict[str, str] | None = None) -> str:
    """One extra reply element, text form ``<Stop>0</Stop>`` or attribute form ``<DiO A1="0"/>``."""
    check_tag(tag)
    if attributes:
        attrs = "".join(f" {check_tag(k, 'attribute')}={quoteattr(str(v))}" for k, v in attributes.items())
        if text is None:
            return f"<{tag}{attrs}/>"
        return f"<{tag}{attrs}>{escape(text)}</{tag}>"
    return f"<{tag}>{escape(text or '')}</{tag}>"


class SenEncoder:
    """Encodes the <Sen> reply: one correction element, fixed extras, the echoed IPOC.

    Every value is clamped to the hard per-cycle limit and a non-finite value becomes 0, whatever the
    caller passes (the last line of defence before the robot); both are counted.
    """

    def __init__(
        self,
        sen_type: str = "ImFree",
        correction_tag: str = "RKorr",
        extras: tuple[str, ...] = (),
        max_step_mm: float = 1.5,
        max_step_deg: float = 0.25,
        decimals: int = 4,
    ) -> None:
        check_tag(correction_tag, "correction tag")
        if not (0 < max_step_mm < 1e6 and 0 < max_step_deg < 1e6):
            raise ValueError("correction limits must be positive and finite")
        if not 1 <= decimals <= 9:
            raise ValueError("decimals must be 1..9")
        f = f"%.{decimals}f"
        self.sen_type = sen_type
        self.correction_tag = correction_tag
        self._head = (
            f"<Sen Type={quoteattr(sen_type)}><{correction_tag} "
            f'X="{f}" Y="{f}" Z="{f}" A="{f}" B="{f}" C="{f}"/>' + "".join(extras) + "<IPOC>"
        )
        self._hold = self._head % (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._limits = (max_step_mm,) * 3 + (max_step_deg,) * 3
        self.clamped = 0  # values cut to the hard limit
        self.non_finite = 0  # values replaced by 0

    def hold(self, ipoc: str) -> bytes:
        """A zero correction (hold still) for this IPOC."""
        return (self._hold + ipoc + "</IPOC></Sen>").encode("ascii")

    def encode(self, corr: tuple[float, ...], ipoc: str) -> bytes:
        """The reply carrying ``corr`` (X Y Z mm, A B C deg) and the IPOC text unchanged."""
        vals = [0.0] * 6
        for i in range(6):
            v = corr[i]
            lim = self._limits[i]
            if v != v or v in (math.inf, -math.inf):
                self.non_finite += 1
                v = 0.0
            elif v > lim:
                self.clamped += 1
                v = lim
            elif v < -lim:
                self.clamped += 1
                v = -lim
            vals[i] = v + 0.0  # -0.0 -> 0.0
        return (self._head % tuple(vals) + ipoc + "</IPOC></Sen>").encode("ascii")


@dataclass(frozen=True)
class RsiConfigFile:
    """What robot_gw needs from the robot's RSI_EthernetConfig.xml."""

    sen_type: str
    correction_tag: str
    extras: tuple[str, ...]  # rendered extra RECEIVE elements, zero/neutral values
    port: int | None
    ip: str | None
    send_tags: tuple[str, ...]
    holdon: tuple[str, ...] = ()  # correction tags with HOLDON="1" (accepted only when allowed)


def _strip_def(tag: str) -> str:
    return tag[4:] if tag.startswith("DEF_") else tag


def parse_rsi_config(text: str | bytes, allow_holdon: bool = False) -> RsiConfigFile:
    """Read SENTYPE, the correction element and the other RECEIVE elements of an RSI_EthernetConfig.xml.

    RECEIVE tags ``RKorr.X`` .. ``RKorr.C`` name attributes of one ``<RKorr/>`` element (the
    correction); a plain tag such as ``DiO`` becomes element text; ``DEF_`` prefixes are dropped.
    STRING elements (e.g. DEF_EStr, a pendant message) are not sent. Raises ValueError if unusable,
    and if a correction element has HOLDON="1" unless ``allow_holdon``: with it the robot repeats the
    last correction on every late cycle, so a dead gateway leaves it moving until the Timeout.
    """
    try:
        root = fromstring(text, forbid_dtd=True, forbid_entities=True, forbid_external=True)
    except (ParseError, DefusedXmlException) as exc:
        raise ValueError(f"RSI config is not usable XML: {exc}") from None
    except (LookupError, ValueError, UnicodeError, RecursionError) as exc:  # e.g. encoding='bogus'
        raise ValueError(f"RSI config is not readable XML: {type(exc).__name__}: {str(exc)[:120]}") from None
    sen = root.findtext("CONFIG/SENTYPE")
    if not sen or not sen.strip():
        raise ValueError("RSI config has no CONFIG/SENTYPE")
    port_text = root.findtext("CONFIG/PORT")
    port = int(port_text.strip()) if port_text and port_text.strip().isdigit() else None
    ip = (root.findtext("CONFIG/IP_NUMBER") or "").strip() or None
    send_tags = tuple(e.get("TAG", "") for e in root.findall("SEND/ELEMENTS/ELEMENT"))
    groups: dict[str, dict[str, str]] = {}
    plain: list[str] = []
    order: list[str] = []
    holding: dict[str, list[tuple[str, str]]] = {}  # element name -> (TAG, HOLDON) where HOLDON != 0
    for e in root.findall("RECEIVE/ELEMENTS/ELEMENT"):
        tag = _strip_def(e.get("TAG", "").strip())
        kind = e.get("TYPE", "").strip().upper()
        if not tag or kind == "STRING":
            continue
        hold = e.get("HOLDON", "0").strip()
        if hold != "0":
            holding.setdefault(tag.split(".", 1)[0], []).append((e.get("TAG", "").strip(), hold[:8]))
        zero = "0"
        if "." in tag:
            name, attr = tag.split(".", 1)
            check_tag(name)
            check_tag(attr, "attribute")
            if name not in groups:
                groups[name] = {}
                order.append(name)
            groups[name][attr] = zero
        else:
            check_tag(tag)
            plain.append(tag)
            order.append(tag)
    corr = [name for name, attrs in groups.items() if all(k in attrs for k in CART_KEYS)]
    if len(corr) != 1:
        raise ValueError(
            f"RSI config RECEIVE list needs exactly one element with X Y Z A B C attributes, found {corr}"
        )
    correction_tag = corr[0]
    held = holding.get(correction_tag, [])
    holdon = tuple(t for t, _v in held)
    if held and not allow_holdon:
        raise ValueError(
            f"RECEIVE/ELEMENTS/ELEMENT TAG={held[0][0]!r} has HOLDON={held[0][1]!r} "
            f"({len(held)} of the {correction_tag} correction elements): the robot would repeat the "
            "last correction on every late cycle and keep moving until its Timeout if robot_gw stopped; "
            "set HOLDON=\"0\" on the correction (docs/RSI.md), or allow_holdon: true in robot_gw's config"
        )
    extras = []
    for name in order:
        if name == correction_tag or name == "IPOC":
            continue
        if name in groups:
            extras.append(render_extra(name, attributes=groups[name]))
        else:
            extras.append(render_extra(name, text="0"))
    return RsiConfigFile(
        sen_type=sen.strip(), correction_tag=correction_tag, extras=tuple(extras),
        port=port, ip=ip, send_tags=send_tags, holdon=holdon,
    )
