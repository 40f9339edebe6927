<?xml version="1.0" encoding="UTF-8"?>
<!--
  xr1's default Fast DDS participant profile (Jazzy's default RMW, rmw_fastrtps_cpp).
  Same transports as Fast DDS's built-in ones (shared memory + UDPv4), with a 32 MiB shared
  memory segment instead of 512 KiB: a 640x480 rgb8 Image (921,600 bytes) does not fit the
  default segment, gets fragmented, and best-effort readers (sensor QoS) then lost ~55 % of
  them at 30 Hz in bench/msgs_bench.py; with this segment none were lost (p50 ~2 ms).
  Used only when FASTRTPS_DEFAULT_PROFILES_FILE is not already set (see transport.py).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>xr1_shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>xr1_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="xr1_default_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>xr1_shm</transport_id>
        <transport_id>xr1_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
