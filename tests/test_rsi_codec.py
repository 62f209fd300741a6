"""RSI codecs: the gateway's (services/robot_gw/rsi.py) and the stand-in's (sim/kuka.py), written
independently, checked against real packets of the public RSI drivers (docs/RSI.md), each other
and hostile input."""

from __future__ import annotations

import math
import random
import re
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.robot_gw.rsi import (
    MAX_PACKET_BYTES,
    RsiError,
    SenEncoder,
    parse_rob,
    parse_rob_reference,
    parse_rsi_config,
    render_extra,
)
from sim.kuka import SenFormatError, correction_of, read_sen, write_rob

# --- the real examples (the public RSI drivers, docs/RSI.md); facts, copied as they are --------------
ROB_1 = (
    b'<Rob Type="KUKA"><RIst X="5.32000" Y="6.4" Z="111.30000" A="12.20000" B="0.00000" C="12.50000"/>'
    b'<AIPos A1="8.2" A2="0" A3="0" A4="0" A5="0" A6="-12.50000"/>'
    b'<EIPos E1="1000.00000" E2="0" E3="0" E4="0" E5="0" E6="6000.00000"/><Delay D="11"/>'
    b"<IPOC>357</IPOC></Rob>"
)
# The second example elides its numbers ("..", "..."); the structure is the fact, the numbers below
# fill the elisions (Tech C11..C110 written out).
ROB_2 = (
    b'<Rob Type="KUKA"><RIst X="1250.1" Y="-3.25" Z="980.0" A="179.9" B="0.5" C="-179.0"/>'
    b'<RSol X="1250.1" Y="-3.25" Z="980.0" A="179.9" B="0.5" C="-179.0"/><Delay D="5"/>'
    b'<Tech C11="0.0" C12="0.0" C13="0.0" C14="0.0" C15="0.0" C16="0.0" C17="0.0" C18="0.0" C19="0.0"'
    b' C110="0.0"/><DiL>0</DiL><Digout o1="0" o2="0" o3="0"/><Source1>38.0</Source1>'
    b"<IPOC>366168</IPOC></Rob>"
)
SEN_1 = (
    b'<Sen Type="ImFree"><EStr>Message</EStr><RKorr X="0.0256" Y="0.0" Z="0.0" A="0.0000" B="0.0" C="0.0"/>'
    b"<DiO>125</DiO><IPOC>366168</IPOC></Sen>"
)
SEN_2 = (
    b'<Sen Type="KROSHU"><Stop>0</Stop><AK A1="-1.000000" A2="0" A3="0" A4="0" A5="0" A6="0"/>'
    b"<IPOC>357</IPOC></Sen>"
)

PARSERS = (parse_rob, parse_rob_reference)


@pytest.mark.parametrize("parse", PARSERS)
def test_real_rob_examples(parse) -> None:
    p = parse(ROB_1)
    assert p.ipoc == "357" and p.ipoc_value == 357
    assert p.rist == (5.32, 6.4, 111.3, 12.2, 0.0, 12.5)
    assert p.delay == 11 and p.rsol is None
    p = parse(ROB_2)
    assert p.ipoc == "366168"
    assert p.rist == (1250.1, -3.25, 980.0, 179.9, 0.5, -179.0)
    assert p.rsol == p.rist and p.delay == 5


def test_real_sen_examples_read_by_the_stand_in() -> None:
    r = read_sen(SEN_1)
    assert r.type == "ImFree" and r.ipoc == "366168"
    assert correction_of(r, "RKorr") == (0.0256, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert r.elements["EStr"][1] == "Message" and r.elements["DiO"][1] == "125"
    r = read_sen(SEN_2)
    assert r.type == "KROSHU" and r.ipoc == "357"
    assert r.elements["Stop"][1] == "0"
    assert r.elements["AK"][0]["A1"] == "-1.000000"
    assert correction_of(r, "RKorr") is None  # no RKorr element: no Cartesian correction


def test_gateway_encoder_writes_the_real_shape_and_the_stand_in_reads_it() -> None:
    enc = SenEncoder("ImFree", "RKorr", (render_extra("DiO", "125"),), decimals=4)
    out = enc.encode((0.0256, 0.0, 0.0, 0.0, 0.0, 0.0), "366168")
    assert out == (
        b'<Sen Type="ImFree"><RKorr X="0.0256" Y="0.0000" Z="0.0000" A="0.0000" B="0.0000" C="0.0000"/>'
        b"<DiO>125</DiO><IPOC>366168</IPOC></Sen>"
    )
    r = read_sen(out)
    assert r.ipoc == "366168" and correction_of(r, "RKorr") == (0.0256, 0, 0, 0, 0, 0)
    stop = SenEncoder("KROSHU", "RKorr", (render_extra("Stop", "0"),)).hold("357")
    assert read_sen(stop).elements["Stop"][1] == "0"


def test_ipoc_is_echoed_byte_for_byte() -> None:
    enc = SenEncoder()
    for ipoc in ("0", "357", "0000357", "18446744073709"):
        rob = f'<Rob Type="KUKA"><RIst X="0" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>{ipoc}</IPOC></Rob>'
        pkt = parse_rob(rob.encode())
        assert pkt.ipoc == ipoc
        assert re.search(rb"<IPOC>(\d+)</IPOC></Sen>$", enc.hold(pkt.ipoc)).group(1) == ipoc.encode()


def test_encoder_clamps_and_never_writes_non_finite() -> None:
    enc = SenEncoder(max_step_mm=1.5, max_step_deg=0.25, decimals=6)
    out = enc.encode((math.nan, math.inf, -math.inf, 10.0, -10.0, 0.1), "1")
    k = correction_of(read_sen(out), "RKorr")
    assert k == (0.0, 0.0, 0.0, 0.25, -0.25, 0.1)
    assert enc.non_finite == 3 and enc.clamped == 2
    assert b"nan" not in out.lower() and b"inf" not in out.lower()


def test_stand_in_writes_what_the_gateway_reads() -> None:
    pkt = write_rob(1000, (1.5, -2.25, 3.0, 4.0, 5.0, -6.0), rsol=(1, 2, 3, 4, 5, 6), aipos=(0,) * 6, delay=7)
    for parse in PARSERS:
        p = parse(pkt)
        assert p.ipoc == "1000" and p.rist == (1.5, -2.25, 3.0, 4.0, 5.0, -6.0) and p.delay == 7


finite = st.floats(min_value=-5000, max_value=5000, allow_nan=False)


@given(pose=st.tuples(*[finite] * 6), seed=st.integers(0, 2**32), ipoc=st.integers(0, 10**15),
       delay=st.integers(0, 10**6))
def test_parser_reads_by_name_in_any_order_precision_and_extras(pose, seed, ipoc, delay) -> None:
    """The stand-in shuffles elements and varies decimals 0..6; values come back within rounding."""
    rng = random.Random(seed)
    pkt = write_rob(ipoc, pose, rsol=pose, aipos=pose, delay=delay, rng=rng,
                    extras=('<DiL>0</DiL>', '<Source1>38.0</Source1>', '<ProgStatus R="3"/>'))
    for parse in PARSERS:
        p = parse(pkt)
        assert p.ipoc_value == ipoc and p.delay == delay
        for got, want in zip(p.rist, pose, strict=True):
            assert abs(got - want) <= 0.5 + 1e-9  # 0 decimals is the coarsest the stand-in writes


# --- hostile and broken input ----------------------------------------------------------------------
BILLION_LAUGHS = (
    b'<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol">'
    + b"".join(b'<!ENTITY lol%d "%s">' % (i, (b"&lol%d;" % (i - 1) if i > 1 else b"&lol;") * 10)
               for i in range(1, 10))
    + b']><Rob Type="KUKA"><RIst X="&lol9;" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>1</IPOC></Rob>'
)
EXTERNAL = (
    b'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>'
    b'<Rob><RIst X="0" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>&xxe;</IPOC></Rob>'
)
PARAM_ENTITY = b'<!DOCTYPE r [<!ENTITY % p SYSTEM "http://127.0.0.1:1/x.dtd"> %p;]><Rob><IPOC>1</IPOC></Rob>'
DEEP = b'<Rob Type="KUKA">' + b"<a>" * 5000 + b"</a>" * 5000 + b"<IPOC>1</IPOC></Rob>"
OVERSIZE = b'<Rob Type="KUKA">' + b"<DiL>0</DiL>" * 4000 + b"<IPOC>1</IPOC></Rob>"

HOSTILE = {
    "billion_laughs": BILLION_LAUGHS,
    "external_entity": EXTERNAL,
    "parameter_entity": PARAM_ENTITY,
    "deep_nesting": DEEP,
    "oversize": OVERSIZE,
    "undefined_entity": b'<Rob><RIst X="&nope;" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>1</IPOC></Rob>',
    "not_rob": b"<Sen><IPOC>1</IPOC></Sen>",
    "empty": b"",
    "binary": bytes(range(256)),
    "two_ipocs": b'<Rob><RIst X="0" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>1</IPOC><IPOC>2</IPOC></Rob>',
    "negative_ipoc": b'<Rob><RIst X="0" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>-4</IPOC></Rob>',
    "huge_ipoc": b'<Rob><RIst X="0" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>' + b"9" * 40 + b"</IPOC></Rob>",
    "truncated": ROB_1[:-9],
}


@pytest.mark.parametrize("parse", PARSERS)
@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_input_is_refused_quickly_without_an_ipoc(parse, name: str) -> None:
    t = time.perf_counter()
    with pytest.raises(RsiError) as err:
        parse(HOSTILE[name])
    assert time.perf_counter() - t < 1.0  # refused, not expanded
    assert err.value.ipoc is None  # nothing to answer: dropped and counted by the shell
    assert len(OVERSIZE) > MAX_PACKET_BYTES


BAD_BODY = {
    "no_rist": b"<Rob><IPOC>42</IPOC></Rob>",
    "nan": b'<Rob><RIst X="nan" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>42</IPOC></Rob>',
    "inf": b'<Rob><RIst X="0" Y="-inf" Z="0" A="0" B="0" C="0"/><IPOC>42</IPOC></Rob>',
    "missing_attr": b'<Rob><RIst X="0" Y="0" Z="0" A="0" B="0"/><IPOC>42</IPOC></Rob>',
    "text_number": b'<Rob><RIst X="zero" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>42</IPOC></Rob>',
    "bad_delay": b'<Rob><RIst X="0" Y="0" Z="0" A="0" B="0" C="0"/><Delay D="x"/><IPOC>42</IPOC></Rob>',
}


@pytest.mark.parametrize("parse", PARSERS)
@pytest.mark.parametrize("name", sorted(BAD_BODY))
def test_readable_ipoc_with_a_bad_body_keeps_the_ipoc_for_a_hold(parse, name: str) -> None:
    with pytest.raises(RsiError) as err:
        parse(BAD_BODY[name])
    assert err.value.ipoc == "42"


def _outcome(parse, data: bytes):
    try:
        p = parse(data)
    except RsiError as exc:
        return ("error", exc.ipoc)
    return ("ok", p.ipoc, p.rist, p.rsol, p.delay)


def _mutate(data: bytes, cuts: list[tuple[int, int, bytes]]) -> bytes:
    b = bytearray(data)
    for pos, length, junk in cuts:
        pos %= len(b) + 1
        b[pos:pos + length] = junk
    return bytes(b)


mutations = st.lists(st.tuples(st.integers(0, 4000), st.integers(0, 8),
                               st.binary(max_size=8) | st.sampled_from([b"<", b">", b"&", b'"', b"/>",
                                                                       b"<a>", b"</IPOC>", b"&amp;"])),
                     max_size=4)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(base=st.sampled_from([ROB_1, ROB_2, *BAD_BODY.values()]), cuts=mutations)
def test_fuzz_gateway_parser_never_crashes_and_agrees_with_defusedxml(base: bytes, cuts) -> None:
    data = _mutate(base, cuts)
    fast = _outcome(parse_rob, data)
    ref = _outcome(parse_rob_reference, data)
    assert fast == ref


@settings(max_examples=300, deadline=None)
@given(data=st.binary(max_size=2048))
def test_fuzz_gateway_parser_on_random_bytes(data: bytes) -> None:
    assert _outcome(parse_rob, data) == _outcome(parse_rob_reference, data)


SEN_HOSTILE = [
    b'<!DOCTYPE r [<!ENTITY a "b">]><Sen Type="ImFree"><IPOC>1</IPOC></Sen>',
    b'<Sen Type="ImFree"><RKorr X="&a;" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>1</IPOC></Sen>',
    b'<Sen Type="ImFree"><A><B/></A><IPOC>1</IPOC></Sen>',
    b'<Sen Type="ImFree"><RKorr X="nan" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>1</IPOC></Sen>',
    b'<Sen Type="ImFree"><IPOC>1</IPOC></Sen>trailing',
    b'<Sen><IPOC>1</IPOC></Sen>',
    b'<Sen Type="ImFree"><IPOC>x</IPOC></Sen>',
    b'<Sen Type="ImFree"><IPOC>1</IPOC><IPOC>2</IPOC></Sen>',
    b"",
    SEN_1[:-5],
]


@pytest.mark.parametrize("data", SEN_HOSTILE)
def test_stand_in_refuses_hostile_replies(data: bytes) -> None:
    with pytest.raises(SenFormatError):
        r = read_sen(data)
        correction_of(r, "RKorr")


@settings(max_examples=400, deadline=None)
@given(base=st.sampled_from([SEN_1, SEN_2, SenEncoder().encode((1, 2, 3, 0.1, 0.2, 0.3), "9")]),
       cuts=mutations)
def test_fuzz_stand_in_reader_raises_only_its_error(base: bytes, cuts) -> None:
    data = _mutate(base, cuts)
    try:
        r = read_sen(data)
        k = correction_of(r, "RKorr")
    except SenFormatError:
        return
    assert r.ipoc.isdigit()
    assert k is None or all(math.isfinite(v) for v in k)


# --- the robot's RSI_EthernetConfig.xml -----------------------------------------------------------
RSI_CONFIG = """<ROOT>
   <CONFIG>
      <IP_NUMBER>192.168.1.25</IP_NUMBER>
      <PORT>59152</PORT>
      <SENTYPE>ImFree</SENTYPE>
      <ONLYSEND>FALSE</ONLYSEND>
   </CONFIG>
   <SEND>
      <ELEMENTS>
         <ELEMENT TAG="DEF_RIst" TYPE="DOUBLE" INDX="INTERNAL" />
         <ELEMENT TAG="DEF_RSol" TYPE="DOUBLE" INDX="INTERNAL" />
         <ELEMENT TAG="DEF_Delay" TYPE="LONG" INDX="INTERNAL" />
         <ELEMENT TAG="DiL" TYPE="LONG" INDX="1" />
      </ELEMENTS>
   </SEND>
   <RECEIVE>
      <ELEMENTS>
         <ELEMENT TAG="DEF_EStr" TYPE="STRING" INDX="INTERNAL" />
         <ELEMENT TAG="DEF_Tech.T2" TYPE="DOUBLE" INDX="INTERNAL" HOLDON="0" />
         <ELEMENT TAG="RKorr.X" TYPE="DOUBLE" INDX="1" HOLDON="0" />
         <ELEMENT TAG="RKorr.Y" TYPE="DOUBLE" INDX="2" HOLDON="0" />
         <ELEMENT TAG="RKorr.Z" TYPE="DOUBLE" INDX="3" HOLDON="0" />
         <ELEMENT TAG="RKorr.A" TYPE="DOUBLE" INDX="4" HOLDON="0" />
         <ELEMENT TAG="RKorr.B" TYPE="DOUBLE" INDX="5" HOLDON="0" />
         <ELEMENT TAG="RKorr.C" TYPE="DOUBLE" INDX="6" HOLDON="0" />
         <ELEMENT TAG="Stop" TYPE="BOOL" INDX="7" HOLDON="0" />
         <ELEMENT TAG="DiO" TYPE="LONG" INDX="8" HOLDON="1" />
      </ELEMENTS>
   </RECEIVE>
</ROOT>
"""


def test_rsi_config_file_gives_sen_type_tag_and_extras() -> None:
    rc = parse_rsi_config(RSI_CONFIG)
    assert rc.sen_type == "ImFree" and rc.correction_tag == "RKorr" and rc.port == 59152
    assert rc.extras == ('<Tech T2="0"/>', "<Stop>0</Stop>", "<DiO>0</DiO>")
    out = SenEncoder(rc.sen_type, rc.correction_tag, rc.extras).hold("5")
    r = read_sen(out)
    assert r.elements["Stop"][1] == "0" and r.elements["Tech"][0] == {"T2": "0"}
    assert correction_of(r, "RKorr") == (0.0,) * 6


def test_rsi_config_without_a_cartesian_correction_is_refused() -> None:
    with pytest.raises(ValueError, match="X Y Z A B C"):
        parse_rsi_config("\n".join(ln for ln in RSI_CONFIG.splitlines() if "RKorr.C" not in ln))
    with pytest.raises(ValueError, match="SENTYPE"):
        parse_rsi_config(RSI_CONFIG.replace("<SENTYPE>ImFree</SENTYPE>", ""))
