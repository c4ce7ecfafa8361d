<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS 2.14 profile: keep every byte, and every socket, on this host.

  Used through FASTRTPS_DEFAULT_PROFILES_FILE (the variable Fast DDS 2.x reads;
  FASTDDS_DEFAULT_PROFILES_FILE is the Fast DDS 3.x name, set too for later
  distributions). scripts/ros_env.sh and hsv_bringup.rosenv set both, with
  ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT: rmw_fastrtps then builds the
  participant from this profile alone. (With LOCALHOST it appends a UDPv4
  transport of its own without allowlist, which binds a socket on 0.0.0.0 and
  one on every interface's address.)

  The builtin transports (SHM + UDPv4 on every interface) are replaced by:
    - shared memory, which carries the data between processes on this host;
    - UDPv4 bound to 127.0.0.1 only, which carries discovery and anything
      shared memory cannot (e.g. samples larger than the SHM segment).
  Discovery listens on a unicast locator on 127.0.0.1 (none on multicast) and
  announces to the initial peers 127.0.0.1 (the first 32 participant ports of
  the domain, maxInitialPeersRange). Every socket is bound to 127.0.0.1.

  HSV_DDS_INTERFACE=<address> (hsv_bringup.rosenv.interface_profile_path)
  generates a copy with <address> added to the allowlist and the block
  between the loopback-discovery markers removed (Fast DDS's own discovery).

  A file that does not parse is reported on stderr as "[XMLPARSER Error]" and
  Fast DDS silently continues with its defaults: check for that line.
-->
<dds>
  <profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>shm_transport</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
        <!-- Participants of a domain a process can find on this host: it announces to
             the first 32 participant ports (rmw_fastrtps's LOCALHOST value; Fast DDS: 4). -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>

    <!-- is_default_profile: rmw_fastrtps builds every participant from it. -->
    <participant profile_name="hsv_localhost_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>shm_transport</transport_id>
          <transport_id>udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <!-- loopback-discovery:start -->
          <!-- A unicast locator (so no default multicast one) and the initial peers. -->
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
          <!-- loopback-discovery:end -->
          <discovery_config>
            <!-- Participant announcement period (Fast DDS default 3 s). Measured here: a
                 process that joins after the others' initial announcements often matches
                 only at their next periodic one, i.e. up to 3 s late; at 0.5 s the worst
                 case seen is 0.7 s. Cost: a few hundred bytes per participant per period,
                 on loopback. -->
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>

    <!-- Writers announce (heartbeat) every 100 ms instead of Fast DDS's 3 s, so a reliable
         writer learns that its last samples were received without waiting seconds: the
         replay tool's final "everything acknowledged" wait and shutdowns are quick. Loop
         traffic is unaffected (readers acknowledge data as it arrives). -->
    <data_writer profile_name="hsv_default_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
