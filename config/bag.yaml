# ROS parameters of the recorder and the player (also their defaults):
#   ros2 run snake_atomic recorder_node --ros-args --params-file config/bag.yaml
recorder_node:
  ros__parameters:
    bag: ""                          # bag folder to create; "" = runs/bag_<UTC date-time>
    regex: ""                        # record only topics matching this (Python re, full match); "" = all
    exclude: ["/rosout", "/parameter_events"]   # never recorded (ROS-internal chatter of every node)
    exclude_regex: ""
    include_hidden: false            # topics with a component starting with '_'
    discovery_period: 0.5            # s between looks at the graph for new topics
    drain_period: 0.01               # s between takes of the waiting messages (timestamps come from DDS)
    flush_interval: 0.5              # s: the open chunk goes to disk at least this often (crash loss bound)
    chunk_size: 1048576              # bytes of messages per zstd chunk (flushed earlier by flush_interval)
    max_bag_size: 0                  # bytes per .mcap file before a split; 0 = never
    max_bag_duration: 0.0            # s per .mcap file before a split; 0 = never
    subscription_depth: 1000         # keep-last depth of the recorder's subscriptions (bursts are not dropped)
replay_node:
  ros__parameters:
    bag: ""                          # the bag folder to play (required)
    rate: 1.0                        # playback speed factor
    loop: false
    start_offset: 0.0                # s into the bag to start from
    delay: 0.5                       # s between creating the publishers and the first message (discovery)
    wait_for_subscribers: false      # start as soon as every non-latched topic has a subscriber (at most `delay` s)
    clock: 0.0                       # Hz: publish /clock from the bag time when the bag has no /clock; 0 = off
    default_depth: 10                # keep-last depth of the player's publishers (DDS does not tell the recorded one)
