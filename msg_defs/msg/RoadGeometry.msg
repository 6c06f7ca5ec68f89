# Road layout in the road frame; published once, transient local.
std_msgs/Header header
# y of each lane marking [m], ascending
float64[] lane_markings
# Speed limit [m/s], -1 for none
float64 speed_limit
