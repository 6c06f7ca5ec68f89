# Predicted acceleration distribution of one maneuver mode, one entry per future step.
uint8 KEEP=0
uint8 LEFT=1
uint8 RIGHT=2
uint8 maneuver
# Maneuver probability per step [0..1]
float64[] probability
# Bivariate normal of (ax, ay) per step [m/s^2]; rho is the correlation [-1..1]
float64[] mu_ax
float64[] mu_ay
float64[] sigma_ax
float64[] sigma_ay
float64[] rho
