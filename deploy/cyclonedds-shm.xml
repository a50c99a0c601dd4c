<?xml version="1.0" encoding="UTF-8" ?>
<!-- Appended to the DDS configuration (CYCLONEDDS_URI = base,this) by deploy/stack.sh up --shm
     (issue 26): Cyclone delivers between processes on this host through iceoryx's shared memory
     (RouDi, iox-roudi, started first with deploy/iceoryx/roudi_config.toml) instead of loopback
     UDP, for every writer and reader whose type is fixed-size and whose QoS iceoryx supports
     (keep-last, volatile or transient-local: every LMT topic, whose strings are bounded since
     issue 22). Discovery and any peer on another host stay on the network. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <SharedMemory>
      <Enable>true</Enable>
      <LogLevel>warn</LogLevel>
    </SharedMemory>
  </Domain>
</CycloneDDS>
