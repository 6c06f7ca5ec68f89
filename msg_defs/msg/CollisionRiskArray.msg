# Risk for one /tracks frame; header stamp = that frame's stamp.
std_msgs/Header header
# True if any risk alerts
bool alert
float64 max_collision_probability
# One per object in the input frame, same order
CollisionRisk[] risks
# Added field: /tracks frames received since the previous CollisionRiskArray and not computed,
# because the node was behind and computed this newer frame instead (sfrs_node frame_policy
# "latest"); 0 = every received frame was computed. Those frames get no CollisionRiskArray.
uint32 frames_skipped
# Added field: /tracks frames lost before the node since the previous CollisionRiskArray (gaps
# in the /tracks publisher's DDS sequence numbers: queue overflow or transport); 0 = none seen
# (not countable while several publishers share /tracks, see /diagnostics lost_frame_detection)
uint32 frames_lost
# Added field: whether this message is a computed /tracks frame or a heartbeat (issue 15: "no
# data" is never "no risk"). MONITOR_OK: computed from a /tracks frame (risks as above).
# MONITOR_INPUT_STALE / MONITOR_NO_INPUT_YET: a heartbeat of sfrs_node, published every
# heartbeat_period_s while no usable /tracks came for input_stale_after_s / since the node
# started: risks empty, alert false, max_collision_probability NaN, header.stamp the node's
# clock (under use_sim_time the last /clock, which can equal the last frame's stamp: tell a
# heartbeat by this field, not by its stamp). The risk is then UNKNOWN, not zero.
uint8 MONITOR_OK=0
uint8 MONITOR_INPUT_STALE=1
uint8 MONITOR_NO_INPUT_YET=2
uint8 monitor_status
# Added field: on a heartbeat, wall-clock seconds since the newest usable /tracks message
# arrived at sfrs_node (how long /tracks has been silent; wall clock also under use_sim_time),
# +inf before the first (MONITOR_NO_INPUT_YET). 0 on a computed frame (MONITOR_OK): it is the
# newest input itself; a wall-clock latency here would make two replays of one bag differ
# (the compute time is on /diagnostics, last_compute_ms).
float64 tracks_age_s
