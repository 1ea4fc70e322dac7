"""NMEA 0183 import: GGA/RMC -> gnss, $PSIMSSB and USBL GGA -> usbl, refused lines counted."""

from __future__ import annotations

import datetime as dt
import math
from functools import reduce

import numpy as np
import pytest

from navfusion.errors import MissionError
from navfusion.importers import import_nmea, parse_datum, write_imported
from navfusion.io.mission import load_mission
from navfusion.io.nmea import UERE_BY_QUALITY, read_nmea

pytest.importorskip("pynmea2")


def sentence(body: str) -> str:
    """$BODY*CS with the XOR checksum of NMEA 0183."""
    checksum = reduce(lambda acc, ch: acc ^ ord(ch), body, 0)
    return f"${body}*{checksum:02X}"


RMC = sentence("GPRMC,235959.00,A,4807.0380,N,01131.0000,E,022.4,084.4,230394,003.1,W")
GGA_SAME_TIME = sentence("GPGGA,235959.00,4807.0380,N,01131.0000,E,1,08,0.9,545.4,M,46.9,M,,")
GGA_AFTER_MIDNIGHT = sentence("GPGGA,000001.00,4807.0400,S,01131.0000,W,2,08,1.2,0.4,M,46.9,M,,")
SSB = sentence("PSIMSSB,000002.500,B01,A,,D,N,F,4807.10000,N,01131.20000,E,105.300,3.500,N,,")
SSB_NO_FIX = sentence("PSIMSSB,000003.500,B01,V,NRy,D,N,M,,,,,N,,")
SSB_CARTESIAN = sentence("PSIMSSB,000004.500,B01,A,,C,H,F,12.5,-40.2,105.3,3.5,N,,")
GGA_NO_FIX = sentence("GPGGA,000005.00,,,,,0,00,,,M,,M,,")
GSA = sentence("GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1")  # parsed, not used
BAD_CHECKSUM = GGA_SAME_TIME[:-2] + "00"
MIDNIGHT_1994_03_24 = 764467200.0  # Unix time of 1994-03-24 00:00 UTC


@pytest.fixture
def log(tmp_path):
    lines = [RMC, GGA_SAME_TIME, GGA_AFTER_MIDNIGHT, SSB, SSB_NO_FIX, SSB_CARTESIAN]
    lines += [GGA_NO_FIX, GSA, BAD_CHECKSUM, "$GPGGA,12x519,48a7.038,N", "serial noise", ""]
    path = tmp_path / "ship.nmea"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_gga_and_rmc_become_gnss_fixes_with_sigma_from_hdop(log):
    nmea = read_nmea(log)
    gnss = nmea.gnss
    assert list(gnss["t"]) == [MIDNIGHT_1994_03_24 - 1.0, MIDNIGHT_1994_03_24 + 1.0]
    assert gnss["lat"].iloc[0] == pytest.approx(48 + 7.038 / 60)
    assert gnss["lon"].iloc[0] == pytest.approx(11 + 31.0 / 60)
    assert gnss["lat"].iloc[1] == pytest.approx(-(48 + 7.04 / 60))  # S
    assert gnss["lon"].iloc[1] == pytest.approx(-(11 + 31.0 / 60))  # W
    # GGA wins over the RMC of the same second: it carries HDOP
    assert gnss["sigma_h"].iloc[0] == pytest.approx(0.9 * UERE_BY_QUALITY[1] / math.sqrt(2))
    assert gnss["sigma_h"].iloc[1] == pytest.approx(1.2 * UERE_BY_QUALITY[2] / math.sqrt(2))


def test_psimssb_becomes_a_usbl_fix(log):
    usbl = read_nmea(log).usbl
    assert len(usbl) == 1
    row = usbl.iloc[0]
    assert row["t"] == pytest.approx(MIDNIGHT_1994_03_24 + 2.5)
    assert row["lat"] == pytest.approx(48 + 7.1 / 60)
    assert row["lon"] == pytest.approx(11 + 31.2 / 60)
    assert row["depth"] == pytest.approx(105.3)
    assert row["sigma_h"] == pytest.approx(3.5)


def test_every_unused_line_is_counted_by_reason(log):
    nmea = read_nmea(log)
    assert dict(nmea.refused) == {
        "checksum": 1,
        "no_checksum": 1,
        "parse": 1,
        "no_fix": 2,
        "not_geographic": 1,
        "unsupported": 1,
        "gnss_duplicate_time": 1,
    }
    assert nmea.first_problem["checksum"] == 9
    used = len(nmea.gnss) + len(nmea.usbl)
    assert used + sum(nmea.refused.values()) == 11  # non-empty lines


def test_missing_checksum_is_refused_unless_allowed(tmp_path):
    path = tmp_path / "plain.nmea"
    path.write_text(RMC + "\n" + GGA_AFTER_MIDNIGHT.split("*")[0] + "\n")
    assert read_nmea(path).refused == {"no_checksum": 1}
    assert len(read_nmea(path, require_checksum=False).gnss) == 2


def test_gga_from_a_usbl_gives_depth(tmp_path):
    path = tmp_path / "usbl.nmea"
    path.write_text(
        sentence("GPGGA,101010.00,4807.0380,N,01131.0000,E,1,08,0.9,-85.2,M,,M,,") + "\n"
    )
    nmea = read_nmea(path, date=dt.date(2024, 5, 17), gga_source="usbl")
    assert nmea.gnss.empty
    assert nmea.usbl["depth"].iloc[0] == pytest.approx(85.2)
    assert nmea.usbl["t"].iloc[0] == pytest.approx(1715940610.0)


def test_a_log_without_date_names_the_option(tmp_path):
    path = tmp_path / "nodate.nmea"
    path.write_text(GGA_SAME_TIME + "\n")
    with pytest.raises(MissionError, match="--date YYYY-MM-DD"):
        read_nmea(path)


def test_import_nmea_takes_the_first_fix_as_datum_and_writes_a_mission(log, tmp_path):
    imported = import_nmea(log)
    settings = imported.mission.settings
    assert settings.datum.lat == pytest.approx(48 + 7.038 / 60)
    assert imported.report.refused["input"]["checksum"] == 1
    assert any("checksum" in line for line in imported.report.lines())
    out = write_imported(imported, tmp_path / "mission")
    mission = load_mission(out)
    assert set(mission.streams) == {"gnss", "usbl"}
    with pytest.raises(MissionError, match="already has stream"):
        write_imported(imported, out)


def test_import_nmea_without_any_fix_is_an_error(tmp_path):
    path = tmp_path / "empty.nmea"
    path.write_text(GSA + "\n" + BAD_CHECKSUM + "\n")
    with pytest.raises(
        MissionError, match=r"no usable GNSS or USBL fix \(checksum 1, unsupported 1\)"
    ):
        import_nmea(path)


def test_parse_datum():
    assert parse_datum("41.5543,-70.705") == (41.5543, -70.705)
    with pytest.raises(MissionError, match="two numbers"):
        parse_datum("41.5")
    with pytest.raises(MissionError, match="out of range"):
        parse_datum("95,10")


# ------------------------------------------------- ZDA, HDT, VTG, PHINS, Sonardyne

ZDA = sentence("GPZDA,235959.50,23,03,1994,00,00")
GGA_LATE = sentence("GPGGA,235959.50,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")
VTG_FIX = sentence("GPVTG,054.7,T,034.4,M,005.5,N,010.2,K")
GGA_NEXT_DAY = sentence("GPGGA,000000.50,4807.039,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")
HDT = sentence("HEHDT,116.581,T")
ATITUD = sentence("PIXSE,ATITUD,-1.641,-0.490")
POSITI = sentence("PIXSE,POSITI,53.10245714,8.83994382,-12.5")
SPEED = sentence("PIXSE,SPEED_,1.000,0.000,0.000")
TIME = sentence("PIXSE,TIME__,003356.016693")
LLD = sentence("PSONLLD,133707.52,2401,A,51.3315406,-0.83563975,999.916,3.0,4.0,0.00,0.62,,,,")
LLD_SHIP = sentence(
    "PSONLLD,133707.59,Ship 1,A,51.3306281,-0.83499295,0.000,0.08,0.08,0.00,0.01,,,,"
)


def test_zda_dates_gga_without_a_date_option(tmp_path):
    path = tmp_path / "zda.nmea"
    path.write_text("\n".join([ZDA, GGA_LATE, VTG_FIX, GGA_NEXT_DAY]) + "\n")
    nmea = read_nmea(path)
    midnight = dt.datetime(1994, 3, 24, tzinfo=dt.UTC).timestamp()
    np.testing.assert_allclose(nmea.gnss["t"], [midnight - 0.5, midnight + 0.5])
    # VTG (no time of its own) belongs to the GGA before it: 5.5 kn = 2.8294 m/s
    assert nmea.gnss["course"].iloc[0] == pytest.approx(54.7)
    assert nmea.gnss["speed"].iloc[0] == pytest.approx(5.5 * 1852 / 3600)
    assert np.isnan(nmea.gnss["speed"].iloc[1])


def test_phins_heading_attitude_and_navigation(tmp_path):
    path = tmp_path / "phins.nmea"
    path.write_text("\n".join([TIME, HDT, ATITUD, POSITI, SPEED]) + "\n")
    nmea = read_nmea(path, date=dt.date(2012, 6, 12))
    t = dt.datetime(2012, 6, 12, tzinfo=dt.UTC).timestamp() + 3600 * 0 + 33 * 60 + 56.016693
    att = nmea.attitude.iloc[0]
    assert att["t"] == pytest.approx(t)
    # PHINS: roll positive port up (= starboard down), pitch positive bow down
    assert (att["roll"], att["pitch"], att["yaw"]) == pytest.approx((-1.641, 0.490, 116.581))
    nav = nmea.navlog.iloc[0]
    assert (nav["lat"], nav["lon"], nav["depth"]) == pytest.approx((53.10245714, 8.83994382, 12.5))
    # 1 m/s east seen from a vehicle heading 116.581 deg (level): forward sin(116.581 deg)
    # = cos(26.581 deg), starboard cos(116.581 deg); the small roll and pitch change them
    # by less than the tolerances
    assert nav["u"] == pytest.approx(np.cos(np.radians(116.581 - 90.0)), abs=2e-3)
    assert nav["v"] == pytest.approx(-np.sin(np.radians(116.581 - 90.0)), abs=2e-2)


def test_untimed_sentences_before_any_time_are_counted(tmp_path):
    path = tmp_path / "untimed.nmea"
    path.write_text("\n".join([HDT, ZDA, GGA_LATE]) + "\n")
    nmea = read_nmea(path)
    assert nmea.refused["no_time"] == 1
    assert len(nmea.attitude) == 0


def test_sonardyne_psonlld_is_a_usbl_fix(tmp_path):
    path = tmp_path / "ranger.nmea"
    path.write_text("\n".join([ZDA, LLD_SHIP, LLD]) + "\n")
    nmea = read_nmea(path)
    assert nmea.refused["vessel"] == 1
    fix = nmea.usbl.iloc[0]
    assert (fix["lat"], fix["lon"], fix["depth"]) == pytest.approx(
        (51.3315406, -0.83563975, 999.916)
    )
    assert fix["sigma_h"] == pytest.approx(np.sqrt((9 + 16) / 2))
    # the time of day of the fix on ZDA's date
    assert fix["t"] == pytest.approx(
        dt.datetime(1994, 3, 23, 13, 37, 7, 520000, tzinfo=dt.UTC).timestamp()
    )
