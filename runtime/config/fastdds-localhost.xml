<?xml version="1.0" encoding="UTF-8" ?>
<!-- tb3nav's Fast DDS profile: all ROS 2 traffic (discovery included) on loopback only.
     UDPv4 restricted to 127.0.0.1 (no shared memory, no other interface) and 127.0.0.1 as the
     initial discovery peer. Used by the tests, CI and `tb3nav demo --transport ros`:
       export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
       export FASTRTPS_DEFAULT_PROFILES_FILE=<site-packages>/tb3nav/runtime/config/fastdds-localhost.xml
     Not for a real robot (the robot and its laptop are on different hosts). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="loopback_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>loopback_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
