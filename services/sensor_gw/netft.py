"""Calibration from the sensor's web server: parse /netftapi2.xml and /netftcalapi.xml.

The parse is pure (bytes in, a frozen Struct out) and hostile-input safe: defusedxml with DTDs
forbidden (so no entity expansion, no external entities), a size cap, a nesting-depth cap and an
element-count cap. Elements are found by name anywhere in the document (the root element's name
differs between firmware versions). The tiny HTTP GET beside it uses urllib with a timeout and no
proxy. Units are converted to SI here, once, from the units the sensor reports; unknown units are
refused, never guessed.
"""

from __future__ import annotations

import http.client
import math
import urllib.error
import urllib.request
from xml.etree.ElementTree import ParseError

import defusedxml
import msgspec
from defusedxml.ElementTree import DefusedXMLParser

MAX_XML_BYTES = 256 * 1024
MAX_DEPTH = 16
MAX_ELEMENTS = 4096

N_PER_LBF = 4.4482216152605  # exact by definition of the avoirdupois pound and g_n
STANDARD_GRAVITY = 9.80665  # m/s^2, N per kgf
N_PER_KGF = STANDARD_GRAVITY
M_PER_IN = 0.0254
M_PER_FT = 0.3048
M_PER_MM = 0.001
M_PER_CM = 0.01
N_PER_KN = 1000.0

FORCE_UNITS_SI: dict[str, float] = {
    "N": 1.0,
    "kN": N_PER_KN,
    "lbf": N_PER_LBF,
    "klbf": 1000.0 * N_PER_LBF,
    "kgf": N_PER_KGF,
    "gf": N_PER_KGF / 1000.0,
}
"""Newtons per reported force unit (names as the Net F/T web pages spell them)."""

TORQUE_UNITS_SI: dict[str, float] = {
    "N-m": 1.0,
    "Nm": 1.0,
    "N-mm": M_PER_MM,
    "Nmm": M_PER_MM,
    "kN-m": N_PER_KN,
    "lbf-in": N_PER_LBF * M_PER_IN,
    "lbf-ft": N_PER_LBF * M_PER_FT,
    "kgf-cm": N_PER_KGF * M_PER_CM,
    "kgf-m": N_PER_KGF,
}
"""Newton metres per reported torque unit."""

WANTED = frozenset({
    "prodname", "cfgcpf", "cfgcpt", "scfgfu", "scfgtu", "cfgmr", "comrdtrate", "comrdtbsiz",
    "calcpf", "calcpt", "scalfu", "scaltu", "calmr", "calsn", "setcfgsel", "cfgcalsel", "cfgnam",
})


class NetFtError(ValueError):
    """Calibration data that is missing, unreadable or not trustworthy."""


class NoPage(NetFtError):
    """The web server answered 404: the page does not exist (older firmware has no netftcalapi.xml)."""


class Calibration(msgspec.Struct, frozen=True, kw_only=True):
    """How to turn RDT counts into SI, and what the sensor says it is."""

    counts_per_n: float  # counts per newton (counts_per_force / N per force unit)
    counts_per_nm: float  # counts per newton metre
    counts_per_force: float  # as reported, per force unit
    counts_per_torque: float  # as reported, per torque unit
    force_units: str
    torque_units: str
    product_name: str = ""
    ranges_si: tuple[float, ...] = ()  # Fx Fy Fz in N, Tx Ty Tz in N m (empty if not reported)
    rdt_rate_hz: float = 0.0  # comrdtrate, 0 if not reported
    source: str = ""  # "sensor" (HTTP) or "config"
    warning: str = ""  # a doubt found while reading (e.g. the two pages disagree)


class _Collector:
    """An XMLParser target that keeps the first text of each wanted leaf element, with caps."""

    def __init__(self) -> None:
        self.depth = 0
        self.elements = 0
        self.values: dict[str, str] = {}
        self._text: list[str] = []

    def start(self, tag: str, attrib: dict[str, str]) -> None:
        self.depth += 1
        self.elements += 1
        if self.depth > MAX_DEPTH:
            raise NetFtError(f"XML nested deeper than {MAX_DEPTH} levels")
        if self.elements > MAX_ELEMENTS:
            raise NetFtError(f"XML has more than {MAX_ELEMENTS} elements")
        self._text = []

    def data(self, text: str) -> None:
        if sum(len(t) for t in self._text) < 1024:
            self._text.append(text)

    def end(self, tag: str) -> None:
        self.depth -= 1
        name = tag.rsplit("}", 1)[-1].lower()
        if name in WANTED and name not in self.values:
            self.values[name] = "".join(self._text).strip()
        self._text = []

    def close(self) -> dict[str, str]:
        return self.values


def parse_fields(xml: bytes) -> dict[str, str]:
    """The wanted elements' texts (lower-case names) of one netft XML page; raises NetFtError."""
    if len(xml) > MAX_XML_BYTES:
        raise NetFtError(f"XML of {len(xml)} bytes is larger than {MAX_XML_BYTES}")
    target = _Collector()
    parser = DefusedXMLParser(target=target, forbid_dtd=True, forbid_entities=True, forbid_external=True)
    try:
        parser.feed(xml)
        parser.close()
        return target.values
    except NetFtError:
        raise
    except defusedxml.DefusedXmlException as exc:
        raise NetFtError(f"XML refused: {type(exc).__name__}") from None
    except ParseError as exc:
        raise NetFtError(f"XML not well-formed: {exc}") from None
    except RecursionError:
        raise NetFtError("XML nested too deeply") from None
    except (LookupError, ValueError, UnicodeError, MemoryError) as exc:
        # e.g. encoding='bogus' (LookupError), 'rot13' or 'zlib' (not text encodings), 'utf-32'
        raise NetFtError(f"XML unreadable: {type(exc).__name__}: {str(exc)[:120]}") from None


def _positive(fields: dict[str, str], names: tuple[str, ...], what: str) -> float:
    """The first of ``names`` present, as a positive finite number; raises NetFtError."""
    for name in names:
        text = fields.get(name)
        if text:
            try:
                value = float(text)
            except ValueError:
                raise NetFtError(f"<{name}> {text[:40]!r} is not a number") from None
            if not math.isfinite(value) or value <= 0:
                raise NetFtError(f"<{name}> {value} is not a positive finite {what}")
            return value
    raise NetFtError(f"no {what} (<{'> or <'.join(names)}>) in the sensor's XML")


def _unit(fields: dict[str, str], names: tuple[str, ...], table: dict[str, float], what: str) -> str:
    for name in names:
        text = fields.get(name)
        if text:
            if text not in table:
                raise NetFtError(f"<{name}> {what} unit {text[:20]!r} is not supported "
                                 f"(supported: {', '.join(table)})")
            return text
    raise NetFtError(f"no {what} unit (<{'> or <'.join(names)}>) in the sensor's XML")


def _ranges(text: str, n_per_fu: float, nm_per_tu: float) -> tuple[float, ...]:
    parts = [p for p in text.replace(",", ";").split(";") if p.strip()]
    if len(parts) != 6:
        return ()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        return ()
    if not all(math.isfinite(v) and v >= 0 for v in values):
        return ()
    return tuple(v * n_per_fu for v in values[:3]) + tuple(v * nm_per_tu for v in values[3:])


def _si_counts(fields: dict[str, str], cpf_name: str, cpt_name: str, fu_names: tuple[str, ...],
               tu_names: tuple[str, ...]) -> tuple[float, float, str, str]:
    cpf = _positive(fields, (cpf_name,), "counts per force")
    cpt = _positive(fields, (cpt_name,), "counts per torque")
    fu = _unit(fields, fu_names, FORCE_UNITS_SI, "force")
    tu = _unit(fields, tu_names, TORQUE_UNITS_SI, "torque")
    return cpf, cpt, fu, tu


def calibration_from_fields(api: dict[str, str], cal: dict[str, str] | None = None) -> Calibration:
    """Counts per unit and units from netftapi2.xml's fields (the active configuration, which is
    what RDT counts are scaled by); netftcalapi.xml's only when netftapi2.xml lacks them.

    When both pages give them and they differ in SI, ``warning`` says so (netftapi2.xml is used).
    """
    cal = cal or {}
    warning = ""
    if api.get("cfgcpf") or api.get("cfgcpt") or not (cal.get("calcpf") or cal.get("calcpt")):
        cpf, cpt, fu, tu = _si_counts({**cal, **api}, "cfgcpf", "cfgcpt", ("scfgfu", "scalfu"),
                                      ("scfgtu", "scaltu"))
        if cal.get("calcpf") and cal.get("calcpt"):
            try:
                ccpf, ccpt, cfu, ctu = _si_counts(cal, "calcpf", "calcpt", ("scalfu",), ("scaltu",))
            except NetFtError as exc:
                warning = f"netftcalapi.xml not usable for a cross-check: {exc}"
            else:
                a = (cpf / FORCE_UNITS_SI[fu], cpt / TORQUE_UNITS_SI[tu])
                b = (ccpf / FORCE_UNITS_SI[cfu], ccpt / TORQUE_UNITS_SI[ctu])
                if any(not math.isclose(x, y, rel_tol=1e-6) for x, y in zip(a, b, strict=True)):
                    warning = (f"netftapi2.xml gives {a[0]:g} counts/N, {a[1]:g} counts/N m; "
                               f"netftcalapi.xml gives {b[0]:g}, {b[1]:g}; using netftapi2.xml")
    else:
        cpf, cpt, fu, tu = _si_counts(cal, "calcpf", "calcpt", ("scalfu",), ("scaltu",))
    merged = {**cal, **api}
    n_per_fu, nm_per_tu = FORCE_UNITS_SI[fu], TORQUE_UNITS_SI[tu]
    rate = 0.0
    if merged.get("comrdtrate"):
        try:
            rate = float(merged["comrdtrate"])
        except ValueError:
            rate = 0.0
    return Calibration(
        counts_per_n=cpf / n_per_fu,
        counts_per_nm=cpt / nm_per_tu,
        counts_per_force=cpf,
        counts_per_torque=cpt,
        force_units=fu,
        torque_units=tu,
        product_name=merged.get("prodname", "")[:80],
        ranges_si=_ranges(api.get("cfgmr") or cal.get("calmr") or "", n_per_fu, nm_per_tu),
        rdt_rate_hz=rate if math.isfinite(rate) and rate > 0 else 0.0,
        source="sensor",
        warning=warning,
    )


def calibration_from_config(cpf: float, cpt: float, force_units: str, torque_units: str) -> Calibration:
    """A calibration the operator wrote into the config (used only when the sensor cannot be read)."""
    fields = {"cfgcpf": repr(cpf), "cfgcpt": repr(cpt), "scfgfu": force_units, "scfgtu": torque_units}
    c = calibration_from_fields(fields)
    return msgspec.structs.replace(c, source="config")


def http_get(host: str, port: int, path: str, timeout: float) -> bytes:
    """GET http://host:port/path, at most MAX_XML_BYTES; raises NetFtError on any failure."""
    url = f"http://{host}:{port}/{path.lstrip('/')}"
    opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))  # a sensor is never proxied
    try:
        with opener.open(url, timeout=timeout) as resp:
            body = resp.read(MAX_XML_BYTES + 1)
            announced = (resp.headers.get("Content-Length") or "").strip()
    except urllib.error.HTTPError as exc:
        raise (NoPage if exc.code == 404 else NetFtError)(f"GET {url}: HTTP {exc.code}") from None
    except (urllib.error.URLError, OSError, ValueError) as exc:
        raise NetFtError(f"GET {url}: {getattr(exc, 'reason', exc)}") from None
    except http.client.HTTPException as exc:  # a bad status line, headers or length: not an OSError
        raise NetFtError(f"GET {url}: bad HTTP response: {type(exc).__name__}: {str(exc)[:120]}") from None
    if len(body) > MAX_XML_BYTES:
        raise NetFtError(f"GET {url}: larger than {MAX_XML_BYTES} bytes")
    if announced.isascii() and announced.isdigit() and int(announced) != len(body):
        raise NetFtError(f"GET {url}: {len(body)} bytes of the {announced[:12]} announced (cut short)")
    return body


def read_calibration(host: str, port: int, timeout: float) -> Calibration:
    """Fetch and parse /netftapi2.xml (required) and /netftcalapi.xml (optional cross-check);
    a calibration page that is served but hostile, malformed or oversized is refused like a bad
    netftapi2.xml; only its absence (HTTP 404) is accepted."""
    api = parse_fields(http_get(host, port, "/netftapi2.xml", timeout))
    try:
        body = http_get(host, port, "/netftcalapi.xml", timeout)
    except NoPage:
        body = None  # older Net F/T firmware has no calibration page; netftapi2.xml suffices
    return calibration_from_fields(api, parse_fields(body) if body is not None else None)
