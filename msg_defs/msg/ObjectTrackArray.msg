# One perception frame: the ego vehicle and every tracked surrounding vehicle.
std_msgs/Header header
ObjectTrack ego
ObjectTrack[] objects
