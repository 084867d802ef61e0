<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Cyclone DDS settings for a large team on one host (more than about 50 robot processes), added after the base
  configuration:
    CYCLONEDDS_URI=file://$PWD/config/cyclonedds_localhost.xml,file://$PWD/config/cyclonedds_large_team.xml
  A reliable writer whose samples are not yet acknowledged by all its matched readers repeats its RTPS heartbeat
  every HeartbeatInterval (Cyclone's default 100 ms), and every reader answers each with an ACKNACK.  With 75 to
  100 participants on two cores (every robot a writer and a reader on every team topic: about 120,000 matched
  writer-reader pairs) a start-up that overloads the host for a moment leaves acknowledgements late, the writers
  heartbeat at 100 ms, the answers load the host further, and it stays saturated: bench/dds_idle.py measured
  95,000-117,000 UDP datagrams a second on loopback for 75-100 idle participants (2,100 at 50), and all of both
  cores, with no robot in them.  With a 1 s interval the same 100 participants use 0.87 % of a core each
  (docs/results/team_idle.md, tenth round).  The price: a lost sample whose writer sends nothing after it is
  repaired within about 1 s instead of 100 ms.
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <Internal>
      <HeartbeatInterval min="100ms" minsched="100ms" max="8s">1s</HeartbeatInterval>
    </Internal>
  </Domain>
</CycloneDDS>
