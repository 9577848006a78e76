nodes:
  - id: src
    path: target/release/dora-src        # relative to this YAML's directory
    inputs:
      tick: dora/timer/millis/1          # or dora/timer/hz/1000
    outputs:
      - out
    # env:
    #   BENCH_COUNT: 10000

  - id: filter
    path: target/release/dora-filter
    inputs:
      in:
        source: src/out
        queue_size: 100                   # default 10, drop-oldest
    outputs:
      - out

  - id: sink
    path: target/release/dora-sink
    inputs:
      in:
        source: filter/out
        queue_size: 100
