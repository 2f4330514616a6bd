# Recorder node. topics: ['all'] = every topic of fps_msgs_py.topics; discover: also any other topic.
# chunk_seconds: a chunk is closed (and flushed) at least this often, so a hard kill loses <= this much.
/**:
  ros__parameters:
    output: ""
    topics: ["all"]
    discover: false
    discover_period: 2.0
    chunk_size: 262144
    chunk_seconds: 1.0
    compression: zstd
    site: APO
    plan: ""
    metrology: ""
    metadata: [""]
