"""SFRS offline: the slow dense reference propagation and the check of the node's answers
against it and against a continuous-space Monte Carlo (docs/design.md). The online SFRS is
:mod:`reach_risk_ros.core.sfrs`."""
