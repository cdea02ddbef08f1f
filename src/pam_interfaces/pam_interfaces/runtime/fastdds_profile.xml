<?xml version="1.0" encoding="UTF-8" ?>
<!-- pam_arm's default Fast DDS profile (pam_interfaces.runtime.discovery). Fast DDS's defaults but:
     user data on UDPv4 127.0.0.1 only (no shared-memory port of the participant's own), participants
     announce themselves 30 times at 100 ms (Fast DDS: 5), then every 0.5 s (3 s), with a 5 s lease
     (20 s), and reliable writers send a heartbeat every 100 ms (3 s). Each process uses a copy with a
     participantID of its own (discovery.participant_profile) -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="pam_arm_participant" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
      </defaultUnicastLocatorList>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseDuration><sec>5</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="pam_arm_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
