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
