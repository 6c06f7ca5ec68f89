# Collision risk between the ego and one surrounding vehicle over the SFRS horizon.
uint8 SAFE_BY_BRS=0
uint8 ESTIMATED=1
# heuristic (HSRS) fallback because no fresh prediction was available
uint8 DEGRADED=2
uint8 INVALID_INPUT=3
uint8 OUT_OF_GRID=4
uint32 object_id
# P_col = 1 - prod_k (1 - sum_{i in H(k)} p_i(k))
float64 collision_probability
# sum_{i in H(k)} p_i(k) for each future step k
float64[] step_probabilities
bool alert
uint8 status
# hsrs, psrs, psrs-3beta or psrs-5beta
string method
# Belief over the method's beta set (empty for hsrs and SAFE_BY_BRS)
float64[] belief
float64 brs_value
# Added field: probability mass that left the SFRS grid over the horizon [0..1]; 0 when no
# SFRS was built (SAFE_BY_BRS, INVALID_INPUT, OUT_OF_GRID, or "SFRS not built" in detail)
float64 probability_outside_grid
# Added field: human-readable reason for the status (empty when nothing to say)
string detail
