# Backward-reachable-set check of one surrounding vehicle against the ego.
uint8 IN_DOMAIN=0
uint8 OUT_OF_DOMAIN=1
uint8 INVALID_INPUT=2
uint32 object_id
# Interpolated value function; > 0 and IN_DOMAIN means verified safe now
float64 value
bool verified_safe
uint8 status
# (x_rel [m], y_rel [m], psi_rel [rad], v_ego [m/s], v_sur [m/s])
float64[] relative_state
