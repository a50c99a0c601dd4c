<?xml version="1.0" encoding="UTF-8" ?>
<!-- Appended to the DDS configuration (CYCLONEDDS_URI = base,this) by a process that holds its
     mounts' whole loops (lmt-drive: the plant and both controllers; common/service/component.cpp):
     Cyclone's writers send a sample over the network only when flushed. dds::Writer flushes after
     every write, except a loop stream's (service::Outlet), which flushes every 10th: the loop's
     readers are in the process and get each sample inside its write, and the recorder and the
     clients outside get the streams in packets of 10 instead of one packet per sample. Cyclone
     0.10.2 applies the setting to writers made after it, so it is configuration, not
     dds_write_set_batch (which misses the writers already made under a publisher). -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <Internal>
      <WriteBatch>true</WriteBatch>
    </Internal>
  </Domain>
</CycloneDDS>
