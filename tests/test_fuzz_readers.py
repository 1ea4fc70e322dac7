"""Property-based fuzzing of every reader: nothing but a MissionError may come out.

Readers: mission folders (CSV text, random CSV bytes, parquet tables of random types),
mission.toml (random TOML documents and bytes), RDI PD0 (mutated real ensembles, random
bytes) and NMEA 0183 (random and mutated sentences, with valid checksums so the field
parsers are reached). Each test's body checks that a read either succeeds or raises
MissionError naming the file (and the row and column where a single bad cell is
planted). The default suite runs FAST examples per test; the ``slow``-marked copies run
SLOW examples each, together more than 10,000 cases (``pytest -m slow
tests/test_fuzz_readers.py``).
"""

from __future__ import annotations

import tempfile
from functools import reduce
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from navfusion.errors import MissionError
from navfusion.importers import import_nmea, import_pd0
from navfusion.io.mission import load_mission
from navfusion.io.settings import load_settings
from navfusion.io.streams import STREAMS

FAST = 60
SLOW = 1000
PD0_SAMPLE = Path("/work/shared/data/ooi-mi-dataset/remus600/adcp_auv_51.pd0")
VALID_TOML = "[datum]\nlat = 10.0\nlon = 20.0\n"
DATUM = (10.0, 20.0)

TOKENS = [
    "",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e309",
    "-0",
    "0x10",
    "1,5",
    "1.2.3",
    "abc",
    '"',
    '""',
    "\x00",
    "é",
    " 1",
    "1 ",
    "+3",
    "1e-320",
    "TRUE",
    "up",
    "down",
    "3",
    "-7.5",
    "12345678901234567890",
    "None",
    "null",
    "\t",
    "1_000",
]


def _settings(n: int):
    return settings(
        max_examples=n,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


def _expect_mission_error(read, *args, **kwargs):
    """Run a reader; the only acceptable failure is a MissionError naming its file."""
    try:
        return read(*args, **kwargs)
    except MissionError as err:
        assert err.file and err.message
        return err


def _fuzz(strategy, check, n):
    @_settings(n)
    @given(strategy)
    def test(case):
        check(case)

    return test


def _pair(name, strategy, check):
    """A FAST test in the default suite and a SLOW copy marked ``slow``."""
    fast = _fuzz(strategy, check, FAST)
    slow = pytest.mark.slow(_fuzz(strategy, check, SLOW))
    return {f"test_{name}": fast, f"test_{name}_many": slow}


_tmp = Path(tempfile.mkdtemp(prefix="navfusion-fuzz-"))


def _folder(name: str) -> Path:
    folder = _tmp / name
    folder.mkdir(exist_ok=True)
    for f in folder.iterdir():
        f.unlink()
    (folder / "mission.toml").write_text(VALID_TOML)
    return folder


# ------------------------------------------------------------------ mission folders: CSV

stream_names = st.sampled_from(sorted(STREAMS))
cells = st.one_of(
    st.sampled_from(TOKENS),
    st.floats(allow_nan=True).map(repr),
    st.integers(-5, 10**6).map(str),
    st.text(max_size=6),
)


@st.composite
def csv_tables(draw):
    """A stream's CSV text: its columns (some dropped, extra or repeated), ragged rows,
    cells from the nasty tokens; ``t`` often increasing so the later checks are reached."""
    name = draw(stream_names)
    columns = list(STREAMS[name].columns)
    if draw(st.booleans()):
        columns = draw(st.lists(st.sampled_from(columns + ["extra", "t"]), max_size=10))
    n_rows = draw(st.integers(0, 8))
    rows = []
    for r in range(n_rows):
        width = len(columns) + (draw(st.integers(-1, 1)) if draw(st.integers(0, 9)) == 0 else 0)
        row = [draw(cells) for _ in range(max(width, 0))]
        if columns[:1] == ["t"] and row and draw(st.integers(0, 3)):
            row[0] = str(float(r))
        rows.append(",".join(row))
    text = ",".join(columns) + "\n" + "\n".join(rows)
    return name, text


def _check_csv_table(case):
    name, text = case
    folder = _folder("csv")
    (folder / f"{name}.csv").write_text(text, encoding="utf-8", errors="surrogatepass")
    _expect_mission_error(load_mission, folder)


def _check_csv_bytes(case):
    name, data = case
    folder = _folder("bytes")
    (folder / f"{name}.csv").write_bytes(data)
    _expect_mission_error(load_mission, folder)


@st.composite
def planted_cells(draw):
    """A valid stream table with one cell that is not a number, at a known row/column."""
    name = draw(st.sampled_from(["imu", "dvl", "depth", "usbl", "gnss", "navlog"]))
    columns = list(STREAMS[name].required)
    n = draw(st.integers(1, 20))
    values = np.arange(n * len(columns), dtype=float).reshape(n, len(columns)) / 7.0
    values[:, 0] = np.arange(n)
    text = [[repr(float(v)) for v in row] for row in values]
    row = draw(st.integers(0, n - 1))
    col = draw(st.integers(0, len(columns) - 1))
    text[row][col] = draw(st.sampled_from(["abc", "1.2.3", "0x10", "--1", "1e", "é", "1_000"]))
    # a whole file (final newline): a last row without it that stops mid-number ("1e") is
    # a cut row, dropped and counted (tests/test_io_errors.py), not a bad cell
    body = "\n".join(",".join(r) for r in text) + "\n"
    return name, ",".join(columns) + "\n" + body, row, columns[col]


def _check_planted(case):
    name, text, row, column = case
    folder = _folder("planted")
    (folder / f"{name}.csv").write_text(text)
    with pytest.raises(MissionError) as err:
        load_mission(folder)
    assert err.value.file.endswith(f"{name}.csv")
    assert (err.value.row, err.value.column) == (row + 1, column)


# ------------------------------------------------------------------ mission folders: parquet

parquet_columns = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=6),
    st.lists(st.integers(-(2**62), 2**62), max_size=6),
    st.lists(st.text(max_size=4), max_size=6),
    st.lists(st.booleans(), max_size=6),
    st.lists(st.one_of(st.none(), st.floats()), max_size=6),
)


@st.composite
def parquet_tables(draw):
    name = draw(stream_names)
    columns = draw(
        st.lists(st.sampled_from(list(STREAMS[name].columns) + ["extra"]), unique=True, max_size=8)
    )
    n = draw(st.integers(0, 6))
    data = {}
    for c in columns:
        values = draw(parquet_columns)
        data[c] = (values + [values[-1] if values else None] * n)[:n] if n else []
    return name, data


def _check_parquet(case):
    name, data = case
    folder = _folder("parquet")
    try:
        pd.DataFrame(data).to_parquet(folder / f"{name}.parquet", index=False)
    except Exception:  # pyarrow cannot store some mixed columns: not a reader case
        return
    _expect_mission_error(load_mission, folder)


def _check_parquet_bytes(case):
    name, data = case
    folder = _folder("parquet-bytes")
    (folder / f"{name}.parquet").write_bytes(b"PAR1" + data + b"PAR1")
    _expect_mission_error(load_mission, folder)


# ------------------------------------------------------------------ mission.toml

toml_leaves = st.one_of(
    st.booleans(),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(),
    st.text(max_size=8),
    st.sampled_from(["navigation", "tactical", "mems"]),
)
toml_keys = st.one_of(
    st.sampled_from(
        [
            "datum",
            "lat",
            "lon",
            "height",
            "imu",
            "grade",
            "dvl",
            "sigma",
            "lever_arm",
            "mounting",
            "usbl",
            "sigma_h",
            "depth",
            "initial",
            "t",
            "roll",
            "yaw",
            "adcp",
            "vehicle",
            "scenario",
            "gyro_arw",
            "bins",
        ]
    ),
    st.text(min_size=1, max_size=6),
)
toml_values = st.recursive(
    toml_leaves,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(toml_keys, inner, max_size=4)
    ),
    max_leaves=12,
)
toml_documents = st.dictionaries(toml_keys, toml_values, max_size=6).map(
    lambda d: {"datum": {"lat": 10.0, "lon": 20.0}, **d} if len(d) % 2 else d
)


def _check_toml(doc):
    path = _folder("toml") / "mission.toml"
    try:
        path.write_text(tomli_w.dumps(doc))
    except (TypeError, ValueError):  # not representable in TOML
        return
    _expect_mission_error(load_settings, path)


def _check_toml_text(text):
    path = _folder("toml-text") / "mission.toml"
    path.write_bytes(text)
    _expect_mission_error(load_settings, path)


toml_text = st.one_of(
    st.binary(max_size=200),
    st.lists(
        st.sampled_from(
            [
                "[datum]",
                "lat = 10",
                "lon = 2e1",
                "[imu]",
                "grade = 'x'",
                "[[datum]]",
                "lat = ",
                "= 3",
                "[dvl]",
                "sigma = -1",
                "\x00",
                "lever_arm = [1, 2]",
                "lat = 'ten'",
                "[datum.lat]",
                "a.b = 1",
            ]
        ),
        max_size=8,
    ).map(lambda lines: "\n".join(lines).encode()),
)


# ------------------------------------------------------------------ PD0


def _pd0_bytes() -> bytes | None:
    return PD0_SAMPLE.read_bytes() if PD0_SAMPLE.is_file() else None


@st.composite
def pd0_mutations(draw):
    """The real file with bytes overwritten, a span cut out or repeated, or truncated."""
    data = bytearray(_pd0_bytes())
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "cut", "repeat", "truncate", "header"]))
        n = len(data)
        if n < 4:
            break
        at = draw(st.integers(0, n - 1))
        if kind == "flip":
            data[at] = draw(st.integers(0, 255))
        elif kind == "cut":
            del data[at : at + draw(st.integers(1, 400))]
        elif kind == "repeat":
            data[at:at] = data[at : at + draw(st.integers(1, 400))]
        elif kind == "truncate":
            del data[at:]
        else:  # a false header start inside the data
            data[at : at + 2] = b"\x7f\x7f"
    return bytes(data)


def _check_pd0(data: bytes):
    path = _folder("pd0") / "adcp.pd0"
    path.write_bytes(data)
    _expect_mission_error(import_pd0, path, datum=DATUM)


pd0_random = st.one_of(
    st.binary(max_size=600), st.binary(max_size=300).map(lambda b: b"\x7f\x7f" + b)
)


# ------------------------------------------------------------------ NMEA


def _sentence(body: str) -> str:
    checksum = reduce(lambda acc, ch: acc ^ ord(ch), body, 0)
    return f"${body}*{checksum:02X}"


NMEA_BODIES = [
    "GPRMC,235959.00,A,4807.0380,N,01131.0000,E,022.4,084.4,230394,003.1,W",
    "GPGGA,235959.00,4807.0380,N,01131.0000,E,1,08,0.9,545.4,M,46.9,M,,",
    "GPGGA,000001.00,4807.0400,S,01131.0000,W,2,08,1.2,0.4,M,46.9,M,,",
    "PSIMSSB,000002.500,B01,A,,D,N,F,4807.10000,N,01131.20000,E,105.300,3.500,N,,",
    "PSIMSSB,000004.500,B01,A,,C,H,F,12.5,-40.2,105.3,3.5,N,,",
    "GPGGA,000005.00,,,,,0,00,,,M,,M,,",
]
field_values = st.one_of(
    st.sampled_from(
        [
            "",
            "A",
            "V",
            "N",
            "S",
            "E",
            "W",
            "M",
            "0",
            "9",
            "999999",
            "-1",
            "1e9",
            "nan",
            "12.5.5",
            "235960",
            "4807.",
            ".",
            "x",
            "991399",
            "0000.0000",
        ]
    ),
    st.text(alphabet="0123456789.-+NSEWAVDCHFM", max_size=12),
)


@st.composite
def nmea_logs(draw):
    lines = []
    for _ in range(draw(st.integers(1, 8))):
        kind = draw(st.integers(0, 3))
        body = draw(st.sampled_from(NMEA_BODIES))
        if kind == 0:  # a valid sentence with fields replaced, checksum recomputed
            fields = body.split(",")
            for _ in range(draw(st.integers(1, 4))):
                fields[draw(st.integers(0, len(fields) - 1))] = draw(field_values)
            if draw(st.booleans()):
                fields = fields[: draw(st.integers(1, len(fields)))]
            lines.append(_sentence(",".join(fields)))
        elif kind == 1:  # random text, sometimes sentence-shaped
            lines.append(("$" if draw(st.booleans()) else "") + draw(st.text(max_size=60)))
        elif kind == 2:  # a valid sentence with a byte changed (checksum now wrong)
            s = _sentence(body)
            at = draw(st.integers(0, len(s) - 1))
            lines.append(s[:at] + draw(st.characters()) + s[at + 1 :])
        else:
            lines.append(_sentence(body))
    return "\n".join(lines) + "\n"


def _check_nmea(text: str):
    path = _folder("nmea") / "ship.nmea"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _expect_mission_error(import_nmea, path, datum=DATUM)


def _check_nmea_bytes(data: bytes):
    path = _folder("nmea-bytes") / "ship.nmea"
    path.write_bytes(data)
    _expect_mission_error(import_nmea, path, datum=DATUM)


# ------------------------------------------------------------------ the tests

globals().update(_pair("mission_csv_tables", csv_tables(), _check_csv_table))
globals().update(
    _pair("mission_csv_bytes", st.tuples(stream_names, st.binary(max_size=300)), _check_csv_bytes)
)
globals().update(_pair("mission_csv_planted_cell", planted_cells(), _check_planted))
globals().update(_pair("mission_parquet_tables", parquet_tables(), _check_parquet))
globals().update(
    _pair(
        "mission_parquet_bytes",
        st.tuples(stream_names, st.binary(max_size=200)),
        _check_parquet_bytes,
    )
)
globals().update(_pair("mission_toml_documents", toml_documents, _check_toml))
globals().update(_pair("mission_toml_text", toml_text, _check_toml_text))
globals().update(_pair("pd0_random_bytes", pd0_random, _check_pd0))
globals().update(_pair("nmea_logs", nmea_logs(), _check_nmea))
globals().update(_pair("nmea_bytes", st.binary(max_size=300), _check_nmea_bytes))

if _pd0_bytes() is not None:
    globals().update(_pair("pd0_mutated_real_file", pd0_mutations(), _check_pd0))
else:

    @pytest.mark.skip(reason=f"{PD0_SAMPLE} absent: no real ensembles to mutate")
    def test_pd0_mutated_real_file():
        pass
