<?xml version="1.0" encoding="UTF-8" ?>
<!-- Appended to the DDS configuration (CYCLONEDDS_URI = base,this) by a process that runs DDS
     Security (--keystore; common/dds/dds.cpp). Cyclone 0.10.2 drops a secured peer's participant
     announcement (SPDP) that arrives before this process's own participant exists ("Remote secure
     participant ... not allowed", ddsi_proxy_participant.c) and only hears it again at the peer's
     next spontaneous announcement, 30 s by default: daemons started together then miss each
     other for up to 30 s. Announcing every second bounds that to about a second (on loopback a
     packet per participant per second). -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <Discovery>
      <SPDPInterval>1s</SPDPInterval>
    </Discovery>
  </Domain>
</CycloneDDS>
