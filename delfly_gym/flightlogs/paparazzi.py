"""Reader for Paparazzi ground-station logs: ``NAME.log`` (XML) + ``NAME.data`` (text).

The ``.log`` is the configuration the ground station ran with: for every aircraft it knew, the
airframe (sections of ``define`` s, including every gain at take-off), the settings list and the
flight plan; and the complete message protocol of that session. The ``.data`` holds one message a
line, ``time ac_id MESSAGE field field ...``, decoded here with the protocol of the SAME ``.log``
(field counts and types; arrays are written ``v,v,v``).

Both files may be gzip-compressed (``.log.gz``, ``.data.gz``; detected by content, not by name).
Anything that cannot be read raises :class:`LogFormatError`, which names the file and the line.

Quirks of the logs this handles:

* The XML is written without escaping ``&`` inside attribute values (``strip_button="step up &
  down"``): bare ampersands are escaped before parsing.
* Attribute names are upper case for most aircraft (``NAME``/``VALUE``) and lower case for some
  (``name``/``value``): both are accepted.
* ``SETTING`` uplinks and the periodic ``DL_VALUE`` echo carry an index into the on-board settings
  list, which is the settings-file order shifted by :data:`SETTINGS_INDEX_OFFSET` (= 1: Paparazzi
  puts a generated telemetry-mode setting, not in the XML, at index 0). Checked on every flight of
  the July 2016 campaign: index 66 is ``delfly_state.h.speed_wind`` (uplinked 0.8 / 1.2 m/s, the
  tunnel speed), 59 is ``speed_control.pitch_offset`` (70 / 50 deg), 14 and 15 the yaw P and D
  gains (echo 850 = ``PSI_PGAIN``). Use :meth:`AircraftConfig.setting_at_index`.
"""

from __future__ import annotations

import gzip
import io
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "SETTINGS_INDEX_OFFSET",
    "AircraftConfig",
    "FieldDef",
    "FlightPlanBlock",
    "LogConfig",
    "LogData",
    "LogFormatError",
    "MessageDef",
    "MessageTable",
    "SettingDef",
    "open_text",
    "read_data",
    "read_log",
]

#: On-board settings index = position in the settings-file list + this offset.
SETTINGS_INDEX_OFFSET = 1

_INT_TYPES = {"int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64"}
_FLOAT_TYPES = {"float", "double"}
_STRING_TYPES = {"string", "char[]"}
# Message classes searched in this order when a name occurs in several.
_CLASS_ORDER = ("telemetry", "datalink", "ground", "alert", "intermcu", "DIA")
_BARE_AMP = re.compile(r"&(?!(?:amp|lt|gt|quot|apos|#[0-9]+|#x[0-9a-fA-F]+);)")


class LogFormatError(ValueError):
    """A log file is missing, corrupt or does not match its protocol.

    ``path`` is the file, ``line`` the 1-based line number (``None`` when the problem is not tied
    to one line)."""

    def __init__(self, path: str | Path, message: str, line: int | None = None) -> None:
        self.path = str(path)
        self.line = line
        where = f"{self.path}, line {line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


def open_text(path: str | Path) -> io.TextIOBase:
    """Open a plain or gzip-compressed text file (gzip detected by its magic bytes)."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            magic = fh.read(2)
    except OSError as exc:
        raise LogFormatError(p, f"cannot open: {exc.strerror or exc}") from exc
    if magic == b"\x1f\x8b":
        return io.TextIOWrapper(gzip.open(p, "rb"), encoding="utf-8", errors="replace")
    return open(p, encoding="utf-8", errors="replace")


def _read_all(path: Path) -> str:
    try:
        with open_text(path) as fh:
            return fh.read()
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise LogFormatError(path, f"cannot read (corrupt compressed file?): {exc}") from exc


# --------------------------------------------------------------------------------------------
# .log (XML)
# --------------------------------------------------------------------------------------------


def _attr(el: ET.Element, name: str, default: str | None = None) -> str | None:
    """Attribute ``name`` in upper or lower case."""
    v = el.get(name.upper())
    if v is None:
        v = el.get(name.lower())
    return default if v is None else v


def _float_or_none(s: str | None) -> float | None:
    if s is None:
        return None
    try:
        return float(s)
    except ValueError:
        return None


@dataclass(frozen=True)
class FieldDef:
    """One field of a message: Paparazzi type (``int32``, ``float``, ``uint8[]``, ...), unit,
    the alternative unit and its coefficient (``value * alt_unit_coef`` is in ``alt_unit``), and
    the names of enumerated values (``values[i]`` names value ``i``) where given."""

    name: str
    type: str
    unit: str | None = None
    alt_unit: str | None = None
    alt_unit_coef: float | None = None
    values: tuple[str, ...] | None = None

    @property
    def is_array(self) -> bool:
        """Whether the field is an array (``type`` ends with ``[]``), strings excluded."""
        return self.type.endswith("[]") and self.type not in _STRING_TYPES

    @property
    def is_string(self) -> bool:
        return self.type in _STRING_TYPES

    @property
    def base_type(self) -> str:
        return self.type[:-2] if self.type.endswith("[]") else self.type


@dataclass(frozen=True)
class MessageDef:
    """A message of the protocol: name, numeric id, class (``telemetry``, ``datalink``, ...),
    fields in order."""

    name: str
    id: int
    msg_class: str
    fields: tuple[FieldDef, ...]

    def field(self, name: str) -> FieldDef:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(f"{self.name} has no field {name!r}")


@dataclass(frozen=True)
class SettingDef:
    """One entry of the settings list (``dl_setting``), in settings-file order (``position`` is
    0-based; the on-board index used by ``SETTING``/``DL_VALUE`` is ``position +
    SETTINGS_INDEX_OFFSET``)."""

    position: int
    var: str
    shortname: str | None
    module: str | None
    min: float | None
    max: float | None
    step: float | None
    values: tuple[str, ...] | None
    param: str | None
    unit: str | None
    alt_unit: str | None
    alt_unit_coef: float | None

    @property
    def index(self) -> int:
        """On-board index (as in ``SETTING``/``DL_VALUE`` messages)."""
        return self.position + SETTINGS_INDEX_OFFSET


@dataclass(frozen=True)
class FlightPlanBlock:
    """A flight-plan block: number (as in ``BLOCK``/``NAV_STATUS.cur_block``) and name."""

    no: int
    name: str


@dataclass(frozen=True)
class AircraftConfig:
    """One aircraft of the log's configuration.

    ``defines`` maps ``"SECTION.NAME"`` to the define's value string, for every ``define`` inside
    an airframe ``section`` (e.g. ``"STABILIZATION_ATTITUDE.PSI_DGAIN": "0"``). ``settings`` is
    the settings list in file order (settings files, then module settings), ``blocks`` the flight
    plan."""

    name: str
    ac_id: int
    airframe: str
    flight_plan: str
    defines: dict[str, str]
    settings: tuple[SettingDef, ...]
    blocks: tuple[FlightPlanBlock, ...]

    def setting_at_index(self, index: int) -> SettingDef | None:
        """The setting an on-board index (``SETTING.index``, ``DL_VALUE.index``) refers to, or
        ``None`` where the XML does not describe it (index 0 and past the list)."""
        pos = index - SETTINGS_INDEX_OFFSET
        return self.settings[pos] if 0 <= pos < len(self.settings) else None

    def setting_by_var(self, var_contains: str) -> SettingDef:
        """The first setting whose variable contains ``var_contains``."""
        for s in self.settings:
            if var_contains in s.var:
                return s
        raise KeyError(f"no setting with a variable containing {var_contains!r}")

    def block_name(self, no: int) -> str | None:
        for b in self.blocks:
            if b.no == no:
                return b.name
        return None


@dataclass(frozen=True, eq=False)
class LogConfig:
    """The parsed ``.log``: start time (UTC epoch s), the ``.data`` file name it names, every
    aircraft by ``ac_id``, the message protocol by class and name."""

    path: str
    time_of_day_s: float | None
    data_file: str | None
    aircraft: dict[int, AircraftConfig]
    protocol: dict[str, dict[str, MessageDef]]

    def message(self, name: str, n_tokens: int | None = None) -> MessageDef | None:
        """Definition of message ``name`` (first class in telemetry, datalink, ground, ... order;
        where ``n_tokens`` is given, preferring a definition with that many fields)."""
        found = [self.protocol[c][name] for c in self._class_order() if name in self.protocol[c]]
        if not found:
            return None
        if n_tokens is not None:
            for m in found:
                if len(m.fields) == n_tokens:
                    return m
        return found[0]

    def _class_order(self) -> list[str]:
        known = [c for c in _CLASS_ORDER if c in self.protocol]
        return known + [c for c in self.protocol if c not in known]


def _parse_values(s: str | None) -> tuple[str, ...] | None:
    return tuple(s.split("|")) if s else None


def _parse_settings(ac: ET.Element) -> tuple[SettingDef, ...]:
    """Settings-file settings (``settings/dl_settings``) in order, then module settings
    (``settings/settings/dl_settings``)."""
    files: list[ET.Element] = []
    modules: list[ET.Element] = []
    for st in ac.findall("settings"):
        nested = st.findall("settings")
        if nested:
            for n in nested:
                modules.extend(n.iter("dl_setting"))
        else:
            files.extend(st.iter("dl_setting"))
    out = []
    for pos, el in enumerate(files + modules):
        out.append(
            SettingDef(
                position=pos,
                var=_attr(el, "var", ""),
                shortname=_attr(el, "shortname"),
                module=_attr(el, "module"),
                min=_float_or_none(_attr(el, "min")),
                max=_float_or_none(_attr(el, "max")),
                step=_float_or_none(_attr(el, "step")),
                values=_parse_values(_attr(el, "values")),
                param=_attr(el, "param"),
                unit=_attr(el, "unit"),
                alt_unit=_attr(el, "alt_unit"),
                alt_unit_coef=_float_or_none(_attr(el, "alt_unit_coef")),
            )
        )
    return tuple(out)


def _parse_aircraft(ac: ET.Element) -> AircraftConfig:
    defines: dict[str, str] = {}
    af = ac.find("airframe")
    if af is not None:
        for sec in af.iter("section"):
            sname = _attr(sec, "name", "")
            for d in sec.findall("define"):
                defines[f"{sname}.{_attr(d, 'name', '')}"] = _attr(d, "value", "")
    blocks = []
    fp = ac.find("dump/flight_plan")
    if fp is not None:
        for b in fp.iter("block"):
            no = _attr(b, "no")
            if no is not None:
                blocks.append(FlightPlanBlock(int(no), _attr(b, "name", "")))
    return AircraftConfig(
        name=_attr(ac, "name", ""),
        ac_id=int(_attr(ac, "ac_id", "-1")),
        airframe=_attr(ac, "airframe", ""),
        flight_plan=_attr(ac, "flight_plan", ""),
        defines=defines,
        settings=_parse_settings(ac),
        blocks=tuple(blocks),
    )


def _parse_protocol(proto: ET.Element) -> dict[str, dict[str, MessageDef]]:
    out: dict[str, dict[str, MessageDef]] = {}
    for mc in proto.findall("msg_class"):
        cname = _attr(mc, "name", "")
        msgs = out.setdefault(cname, {})
        for m in mc.findall("message"):
            fields = tuple(
                FieldDef(
                    name=_attr(f, "name", ""),
                    type=_attr(f, "type", ""),
                    unit=_attr(f, "unit"),
                    alt_unit=_attr(f, "alt_unit"),
                    alt_unit_coef=_float_or_none(_attr(f, "alt_unit_coef")),
                    values=_parse_values(_attr(f, "values")),
                )
                for f in m.findall("field")
            )
            name = _attr(m, "name", "")
            msgs[name] = MessageDef(name=name, id=int(_attr(m, "id", "-1")), msg_class=cname, fields=fields)
    return out


def read_log(path: str | Path) -> LogConfig:
    """Parse a ``.log`` (plain or gzip): configuration of every aircraft and the protocol."""
    p = Path(path)
    text = _BARE_AMP.sub("&amp;", _read_all(p))
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        line, col = exc.position
        raise LogFormatError(p, f"not well-formed XML (column {col}): {exc.msg}", line) from exc
    if root.tag != "configuration":
        raise LogFormatError(p, f"root element is <{root.tag}>, expected <configuration>", 1)
    proto = root.find("protocol")
    if proto is None:
        raise LogFormatError(p, "no <protocol> element: not a Paparazzi log")
    aircraft = {}
    conf = root.find("conf")
    for ac in conf.findall("aircraft") if conf is not None else []:
        a = _parse_aircraft(ac)
        aircraft[a.ac_id] = a
    return LogConfig(
        path=str(p),
        time_of_day_s=_float_or_none(root.get("time_of_day")),
        data_file=root.get("data_file"),
        aircraft=aircraft,
        protocol=_parse_protocol(proto),
    )


# --------------------------------------------------------------------------------------------
# .data (text, one message a line)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MessageTable:
    """Every occurrence of one message: ``t_s`` (s since the log start), ``line`` (1-based line
    numbers in the ``.data``) and one column per field, raw as logged (no unit scaling): numeric
    scalar fields as float64 arrays (integers are exact below 2^53), arrays as 2-D float64 arrays
    when all rows have the same length (else a tuple of 1-D arrays), strings as tuples of str.
    Use :meth:`scaled` for ``value * alt_unit_coef``."""

    definition: MessageDef
    t_s: np.ndarray
    line: np.ndarray
    columns: dict[str, np.ndarray | tuple]

    def __len__(self) -> int:
        return len(self.t_s)

    def __getitem__(self, field_name: str) -> np.ndarray:
        return self.columns[field_name]

    def scaled(self, field_name: str) -> np.ndarray:
        """Column times the field's ``alt_unit_coef`` (unchanged where it has none)."""
        coef = self.definition.field(field_name).alt_unit_coef
        col = np.asarray(self.columns[field_name], dtype=np.float64)
        return col * coef if coef is not None else col


@dataclass(frozen=True, eq=False)
class LogData:
    """A decoded ``.data``: the messages of one aircraft by name."""

    path: str
    ac_id: int
    messages: dict[str, MessageTable] = field(default_factory=dict)

    def __contains__(self, name: str) -> bool:
        return name in self.messages

    def __getitem__(self, name: str) -> MessageTable:
        return self.messages[name]

    def get(self, name: str) -> MessageTable | None:
        return self.messages.get(name)


def _convert(fdef: FieldDef, tok: str, path: Path, lineno: int) -> float | str | np.ndarray:
    try:
        if fdef.is_string:
            return tok
        if fdef.is_array:
            parts = [p for p in tok.split(",") if p != ""]
            return np.array([float(p) for p in parts], dtype=np.float64)
        if fdef.type in _INT_TYPES:
            return float(int(tok))
        if fdef.type in _FLOAT_TYPES:
            return float(tok)
        return float(tok)
    except ValueError as exc:
        raise LogFormatError(path, f"field {fdef.name} ({fdef.type}) cannot be read from {tok!r}", lineno) from exc


def _iter_lines(path: Path) -> Iterator[tuple[int, str]]:
    try:
        with open_text(path) as fh:
            yield from enumerate(fh, start=1)
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise LogFormatError(path, f"cannot read (corrupt compressed file?): {exc}") from exc


def read_data(path: str | Path, config: LogConfig, ac_id: int | None = None) -> LogData:
    """Decode a ``.data`` (plain or gzip) with the protocol of ``config``.

    ``ac_id`` selects the aircraft; by default the one with the most lines. Messages of other
    aircraft are skipped, as are blank lines. A line with an unknown message, a wrong number of
    fields or an unreadable value raises :class:`LogFormatError` naming the file and the line."""
    p = Path(path)
    rows: dict[str, list[tuple[int, float, list[str]]]] = {}
    counts: dict[str, int] = {}
    for lineno, raw in _iter_lines(p):
        tok = raw.split()
        if not tok:
            continue
        if len(tok) < 3:
            raise LogFormatError(p, f"expected 'time ac_id MESSAGE ...', got {raw.strip()!r}", lineno)
        try:
            t = float(tok[0])
        except ValueError as exc:
            raise LogFormatError(p, f"time {tok[0]!r} is not a number", lineno) from exc
        counts[tok[1]] = counts.get(tok[1], 0) + 1
        rows.setdefault(tok[1] + " " + tok[2], []).append((lineno, t, tok[3:]))
    if not rows:
        raise LogFormatError(p, "no messages (empty file)")
    if ac_id is None:
        ac_key = max(counts, key=counts.get)
    else:
        ac_key = str(ac_id)
    try:
        ac_int = int(ac_key)
    except ValueError:
        ac_int = -1
    messages: dict[str, MessageTable] = {}
    for key, lines in rows.items():
        sender, name = key.split(" ", 1)
        if sender != ac_key:
            continue
        mdef = config.message(name, len(lines[0][2]))
        if mdef is None:
            raise LogFormatError(p, f"message {name} is not in the protocol of {config.path}", lines[0][0])
        messages[name] = _table(p, mdef, lines)
    return LogData(path=str(p), ac_id=ac_int, messages=messages)


def _table(path: Path, mdef: MessageDef, lines: list[tuple[int, float, list[str]]]) -> MessageTable:
    nf = len(mdef.fields)
    last_is_string = nf > 0 and mdef.fields[-1].is_string
    cols: list[list] = [[] for _ in range(nf)]
    for lineno, _t, vals in lines:
        if len(vals) != nf:
            if last_is_string and len(vals) > nf:
                vals = [*vals[: nf - 1], " ".join(vals[nf - 1 :])]
            else:
                raise LogFormatError(path, f"{mdef.name} has {len(vals)} fields, the protocol defines {nf}", lineno)
        for i, (fdef, tok) in enumerate(zip(mdef.fields, vals, strict=True)):
            cols[i].append(_convert(fdef, tok, path, lineno))
    columns: dict[str, np.ndarray | tuple] = {}
    for fdef, col in zip(mdef.fields, cols, strict=True):
        if fdef.is_string:
            columns[fdef.name] = tuple(col)
        elif fdef.is_array:
            lengths = {len(c) for c in col}
            columns[fdef.name] = np.vstack(col) if len(lengths) == 1 and col else tuple(col)
        else:
            columns[fdef.name] = np.asarray(col, dtype=np.float64)
    return MessageTable(
        definition=mdef,
        t_s=np.array([r[1] for r in lines], dtype=np.float64),
        line=np.array([r[0] for r in lines], dtype=np.int64),
        columns=columns,
    )
