"""xr1's Fast DDS profile: chosen only when nothing else is, and Fast DDS accepts it."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

from xr1_msgs_py import transport

_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE", "XR1_FASTDDS_PROFILE",
         "RMW_IMPLEMENTATION")


def _clean(monkeypatch):
    for var in _VARS:
        monkeypatch.delenv(var, raising=False)


def test_profile_is_set_only_when_nothing_else_is_chosen(monkeypatch):
    _clean(monkeypatch)
    assert transport.configure_fastdds()
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(transport.PROFILE)
    _clean(monkeypatch)
    monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", "/mine.xml")
    assert not transport.configure_fastdds()
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/mine.xml"
    _clean(monkeypatch)
    monkeypatch.setenv("XR1_FASTDDS_PROFILE", "0")
    assert not transport.configure_fastdds() and "FASTRTPS_DEFAULT_PROFILES_FILE" not in os.environ
    _clean(monkeypatch)
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")
    assert not transport.configure_fastdds() and "FASTRTPS_DEFAULT_PROFILES_FILE" not in os.environ


def test_profile_has_a_segment_that_fits_a_vga_image_and_fast_dds_parses_it():
    ns = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(transport.PROFILE).getroot()
    segment = int(root.find(".//p:transport_descriptor/p:segment_size", ns).text)
    assert segment >= 5 * 640 * 480 * 3  # a keep-last-5 history of VGA rgb8 frames
    env = {**os.environ, "FASTRTPS_DEFAULT_PROFILES_FILE": str(transport.PROFILE)}
    done = subprocess.run(
        [sys.executable, "-c", "import rclpy; rclpy.init(); rclpy.create_node('profile_check')"
         "; print('ok')"], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == "ok"
    assert "XMLPARSER" not in done.stderr and "Error" not in done.stderr, done.stderr
