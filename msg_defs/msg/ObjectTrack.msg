# One tracked vehicle in the road frame (x along the driving direction, y to the left), SI units.
uint32 id
# Bounding-box centre [m]
float64 x
float64 y
# Velocity [m/s]
float64 vx
float64 vy
# Acceleration [m/s^2]
float64 ax
float64 ay
# Box size [m]: length along x, width along y
float32 length
float32 width
# Lane index (highD laneId convention); -1 when unknown
int32 lane_id
