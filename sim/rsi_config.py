"""The KUKA stand-in's own reader of an RSI_EthernetConfig.xml: what the robot controller takes from it.

Where it sends (IP_NUMBER, PORT), the Sen Type it expects back (SENTYPE), what each packet carries
(the SEND list), the correction it applies (the RECEIVE element with X Y Z A B C) and whether a late
cycle repeats it (HOLDON), and the ETHERNET object's Timeout if the file notes it (``<!-- Timeout
N: ... -->``, as ``hrc kuka-files`` writes it; the real Timeout lives in the RSI context).

It shares nothing with robot_gw's parser (a stand-in never borrows the code it checks): a small
strict scanner of its own, no XML library. No DTD, no CDATA, only the five predefined entities,
bounded size and depth; anything else is an :class:`RsiConfigError` with the reason, never another
exception.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

MAX_BYTES = 256 * 1024
MAX_DEPTH = 8
MAX_NODES = 4096
MAX_CHANNELS = 64
CORRECTION_KEYS = ("X", "Y", "Z", "A", "B", "C")
TYPES = ("BOOL", "STRING", "LONG", "DOUBLE")


class RsiConfigError(ValueError):
    """An RSI_EthernetConfig.xml the stand-in (like the controller) cannot use; the message says why."""


@dataclass
class _Node:
    name: str
    attrs: dict[str, str]
    children: list[_Node] = field(default_factory=list)
    text: str = ""

    def child(self, name: str) -> _Node | None:
        found = [c for c in self.children if c.name == name]
        if len(found) > 1:
            raise RsiConfigError(f"<{self.name}> has {len(found)} <{name}> elements")
        return found[0] if found else None


_NAME = r"[A-Za-z_][A-Za-z0-9_.\-]*"
_TOKEN = re.compile(
    r"(?P<comment><!--(?P<ctext>.*?)-->)"
    r"|(?P<pi><\?.*?\?>)"
    r"|(?P<bang><!)"
    rf"|(?P<end></(?P<ename>{_NAME})\s*>)"
    rf"|(?P<start><(?P<sname>{_NAME})(?P<attrs>(?:\s++{_NAME}\s*+=\s*+(?:\"[^\"<]*+\"|'[^'<]*+'))*+)\s*+(?P<empty>/?)>)"
    r"|(?P<text>[^<]+)"
    r"|(?P<bad><)",
    re.DOTALL,
)
_ATTR = re.compile(rf"({_NAME})\s*=\s*(?:\"([^\"<]*)\"|'([^'<]*)')")
_ENTITY = re.compile(r"&([A-Za-z]+);")
_ENTITIES = {"amp": "&", "lt": "<", "gt": ">", "quot": '"', "apos": "'"}
_TIMEOUT = re.compile(r"^\s*Timeout\s+([0-9]{1,6})\s*:")
_OCTET = r"(25[0-5]|2[0-4][0-9]|1[0-9][0-9]|[1-9]?[0-9])"
_IPV4 = re.compile(rf"^{_OCTET}(\.{_OCTET}){{3}}$")


def _unescape(s: str) -> str:
    def sub(m: re.Match[str]) -> str:
        if m.group(1) not in _ENTITIES:
            raise RsiConfigError(f"entity &{m.group(1)}; (only the five predefined ones)")
        return _ENTITIES[m.group(1)]

    rest = _ENTITY.sub(sub, s)
    if "&" in _ENTITY.sub("", s):
        raise RsiConfigError("a & that starts none of the five predefined entities (write &amp;)")
    return rest


def _scan(text: str) -> tuple[_Node, list[str]]:
    """The document's root element and its comments' texts."""
    stack: list[_Node] = []
    root: _Node | None = None
    comments: list[str] = []
    nodes = 0
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or m.group("bad") is not None:
            raise RsiConfigError(f"not a well-formed tag at character {pos}")
        if m.group("bang") is not None and m.group("comment") is None:
            raise RsiConfigError("a DTD or CDATA section (not in an RSI config)")
        if m.group("comment") is not None:
            body = m.group("ctext")
            if "--" in body or body.endswith("-"):
                raise RsiConfigError("'--' inside a comment")
            comments.append(body)
        elif m.group("pi") is not None:
            if pos != 0 and text[:pos].strip(" \t\r\n\ufeff"):
                raise RsiConfigError("an XML declaration or processing instruction after the start")
        elif m.group("start") is not None:
            if root is not None and not stack:
                raise RsiConfigError(f"<{m.group('sname')}> after the root element")
            nodes += 1
            if nodes > MAX_NODES or len(stack) >= MAX_DEPTH:
                raise RsiConfigError("too many or too deeply nested elements")
            attrs: dict[str, str] = {}
            for a in _ATTR.finditer(m.group("attrs")):
                if a.group(1) in attrs:
                    raise RsiConfigError(f"<{m.group('sname')}> has {a.group(1)} twice")
                attrs[a.group(1)] = _unescape(a.group(2) if a.group(2) is not None else a.group(3))
            node = _Node(m.group("sname"), attrs)
            if stack:
                stack[-1].children.append(node)
            else:
                root = node
            if not m.group("empty"):
                stack.append(node)
        elif m.group("end") is not None:
            if not stack or stack[-1].name != m.group("ename"):
                raise RsiConfigError(f"</{m.group('ename')}> does not close the open element")
            stack.pop()
        else:
            chunk = m.group("text")
            if stack:
                stack[-1].text += _unescape(chunk)
            elif chunk.strip(" \t\r\n\ufeff"):
                raise RsiConfigError("text outside the root element")
        pos = m.end()
    if root is None:
        raise RsiConfigError("no root element")
    if stack:
        raise RsiConfigError(f"<{stack[-1].name}> is never closed")
    return root, comments


@dataclass(frozen=True)
class Element:
    """One ELEMENT of the SEND or RECEIVE list."""

    tag: str
    type: str
    indx: str
    holdon: str = "0"


@dataclass(frozen=True)
class RsiConfig:
    """What the controller takes from its RSI_EthernetConfig.xml (and the noted Timeout)."""

    ip: str
    port: int
    sen_type: str
    send: tuple[Element, ...]
    receive: tuple[Element, ...]
    correction_tag: str
    correction_holdon: bool  # HOLDON="1" on a correction element: a late cycle repeats the last one
    timeout: int | None  # the ETHERNET object's Timeout if the file notes it

    @property
    def send_tags(self) -> tuple[str, ...]:
        """The SEND list's TAGs, DEF_ prefixes kept."""
        return tuple(e.tag for e in self.send)

    def kuka_options(self) -> dict[str, object]:
        """The stand-in's options this file decides (sim.kuka.KukaOptions fields)."""
        out: dict[str, object] = {
            "gateway": (self.ip, self.port), "sen_type": self.sen_type, "correction_tag": self.correction_tag,
            "holdon": self.correction_holdon, "send_rsol": "DEF_RSol" in self.send_tags,
            "send_delay": "DEF_Delay" in self.send_tags, "send_aipos": "DEF_AIPos" in self.send_tags,
        }
        if self.timeout is not None:
            out["timeout"] = self.timeout
        return out


def _text(config: _Node, name: str) -> str:
    node = config.child(name)
    if node is None or node.children:
        raise RsiConfigError(f"CONFIG/{name} is missing" if node is None else f"CONFIG/{name} has children")
    value = node.text.strip()
    if not value:
        raise RsiConfigError(f"CONFIG/{name} is empty")
    return value


def _elements(root: _Node, section: str) -> tuple[Element, ...]:
    sec = root.child(section)
    if sec is None:
        return ()
    holder = sec.child("ELEMENTS")
    if holder is None:
        return ()
    out = []
    for i, e in enumerate(holder.children):
        where = f"{section}/ELEMENTS/ELEMENT[{i}]"
        if e.name != "ELEMENT":
            raise RsiConfigError(f"{where}: <{e.name}> is not an ELEMENT")
        tag = e.attrs.get("TAG", "").strip()
        kind = e.attrs.get("TYPE", "").strip().upper()
        indx = e.attrs.get("INDX", "").strip().upper()
        hold = e.attrs.get("HOLDON", "0").strip()
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)?", tag):
            raise RsiConfigError(f"{where}: TAG {tag[:40]!r} is not NAME or NAME.ATTRIBUTE")
        if kind not in TYPES:
            raise RsiConfigError(f"{where} TAG={tag!r}: TYPE {kind[:20]!r}, not one of {', '.join(TYPES)}")
        if indx != "INTERNAL" and not (indx.isdigit() and 1 <= int(indx) <= MAX_CHANNELS):
            raise RsiConfigError(f"{where} TAG={tag!r}: INDX {indx[:20]!r}, not INTERNAL or "
                                 f"1..{MAX_CHANNELS}")
        if hold not in ("0", "1"):
            raise RsiConfigError(f"{where} TAG={tag!r}: HOLDON {hold[:20]!r}, not 0 or 1")
        out.append(Element(tag, kind, indx, hold))
    return tuple(out)


def _timeout(comments: list[str]) -> int | None:
    found = {int(m.group(1)) for c in comments if (m := _TIMEOUT.match(c))}
    if len(found) > 1:
        raise RsiConfigError(f"two different Timeout notes: {sorted(found)}")
    if found and not 1 <= min(found) <= 100000:
        raise RsiConfigError(f"Timeout {min(found)}: not 1..100000 late cycles")
    return found.pop() if found else None


def read_rsi_config(data: bytes | str) -> RsiConfig:
    """Read an RSI_EthernetConfig.xml; RsiConfigError, never another exception, if a robot cannot use it."""
    if isinstance(data, bytes):
        if len(data) > MAX_BYTES:
            raise RsiConfigError(f"longer than {MAX_BYTES} bytes")
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise RsiConfigError(f"not UTF-8 (byte {exc.start})") from None
    else:
        text = data
        if len(text) > MAX_BYTES:
            raise RsiConfigError(f"longer than {MAX_BYTES} characters")
    root, comments = _scan(text.removeprefix("\ufeff"))
    if root.name != "ROOT":
        raise RsiConfigError(f"the root element is <{root.name}>, not <ROOT>")
    config = root.child("CONFIG")
    if config is None:
        raise RsiConfigError("no CONFIG")
    ip = _text(config, "IP_NUMBER")
    if not _IPV4.match(ip):
        raise RsiConfigError(f"CONFIG/IP_NUMBER {ip[:40]!r} is not an IPv4 address")
    port_text = _text(config, "PORT")
    if not (port_text.isascii() and port_text.isdigit() and len(port_text) <= 5
            and 0 < int(port_text) < 65536):
        raise RsiConfigError(f"CONFIG/PORT {port_text[:20]!r} is not a port (1..65535)")
    sen_type = _text(config, "SENTYPE")
    if not re.fullmatch(r"[A-Za-z0-9_\-]{1,64}", sen_type):
        raise RsiConfigError(f"CONFIG/SENTYPE {sen_type[:40]!r} is not a plain name")
    only = config.child("ONLYSEND")
    if only is not None and only.text.strip().upper() == "TRUE":
        raise RsiConfigError("CONFIG/ONLYSEND is TRUE: that robot expects no replies")
    send = _elements(root, "SEND")
    receive = _elements(root, "RECEIVE")
    if "DEF_RIst" not in {e.tag for e in send}:
        raise RsiConfigError("the SEND list has no DEF_RIst: the stand-in always sends the actual pose")
    groups: dict[str, dict[str, Element]] = {}
    for e in receive:
        if "." in e.tag:
            name, attr = e.tag.split(".", 1)
            groups.setdefault(name.removeprefix("DEF_"), {})[attr] = e
    corr = [name for name, attrs in groups.items() if all(k in attrs for k in CORRECTION_KEYS)]
    if len(corr) != 1:
        raise RsiConfigError(f"the RECEIVE list needs exactly one element with X Y Z A B C, found {corr}")
    tag = corr[0]
    holdon = any(groups[tag][k].holdon == "1" for k in CORRECTION_KEYS)
    return RsiConfig(ip=ip, port=int(port_text), sen_type=sen_type, send=send, receive=receive,
                     correction_tag=tag, correction_holdon=holdon, timeout=_timeout(comments))
