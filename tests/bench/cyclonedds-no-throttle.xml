<?xml version="1.0" encoding="UTF-8" ?>
<!-- A lever measured by bench_loop (tests/bench/README.md, row 12), not deployed: Cyclone's writer
     throttling off. By default a reliable writer's high watermark starts at 30 kB of unacked data
     and adapts; beyond it dds_write blocks (up to max_blocking_time) until readers acknowledge.
     With the answers written from the receive thread (the listeners), a slow reader (the
     recorder) then stalls the thread that would process the acknowledgements. Appended to
     CYCLONEDDS_URI after deploy/cyclonedds.xml. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <Internal>
      <Watermarks>
        <WhcAdaptive>false</WhcAdaptive>
        <WhcHighInit>4MB</WhcHighInit>
        <WhcHigh>4MB</WhcHigh>
      </Watermarks>
    </Internal>
  </Domain>
</CycloneDDS>
