"""Stochastic forward reachable sets (paper section 3): grid, input probabilities, propagation.

PSRS (prediction-based, confidence-aware, eqs. u, u-betas-assist, transition-t, beta_update)
and the HSRS baseline (Althoff et al. 2009), the collision probability P_col and a ROS-free
risk monitor that the ``sfrs_node`` feeds.
"""
