# Multi-modal acceleration prediction of one surrounding vehicle.
uint32 object_id
# Step length [s] of the per-step arrays in modes
float64 dt
ManeuverAccel[] modes
