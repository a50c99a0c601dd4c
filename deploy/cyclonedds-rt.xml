<?xml version="1.0" encoding="UTF-8" ?>
<!-- Appended to the DDS configuration (CYCLONEDDS_URI = base,this) by a daemon started with
     --rt-recv when the process may create SCHED_FIFO threads (common/dds/dds.cpp; otherwise it
     warns and keeps normal scheduling): Cyclone's receive thread at SCHED_FIFO 70, below the
     plant's step thread (80), so that a sample is delivered (and a listener runs) without
     waiting behind other work. Cyclone 0.10.2's Threads accepts "recv" but not "recvUC", so all
     traffic goes to the one "recv" thread (Internal/MultipleReceiveThreads=false). Kept apart
     from cyclonedds.xml because an unprivileged process fails to create a participant with it. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <Threads>
      <Thread name="recv">
        <Scheduling>
          <Class>realtime</Class>
          <Priority>70</Priority>
        </Scheduling>
      </Thread>
    </Threads>
    <Internal>
      <MultipleReceiveThreads>false</MultipleReceiveThreads>
    </Internal>
  </Domain>
</CycloneDDS>
