# Risk for one /tracks frame; header stamp = that frame's stamp.
std_msgs/Header header
# True if any risk alerts
bool alert
float64 max_collision_probability
# One per object in the input frame, same order
CollisionRisk[] risks
