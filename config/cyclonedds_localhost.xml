<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Cyclone DDS configuration for one host without multicast: loopback only, unicast discovery to
  localhost, automatic participant index.  This is what ROS 2 nodes run with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST do, and what the tests use:
    CYCLONEDDS_URI=file://$PWD/config/cyclonedds_localhost.xml
  MaxAutoParticipantIndex bounds the number of DDS participants (processes) on the host per domain: 120, for
  100 robot processes (bench/team_idle.py) and the tools beside them (60 stopped the 61st robot process).
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1" multicast="false"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>120</MaxAutoParticipantIndex>
      <Peers>
        <Peer Address="localhost"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
