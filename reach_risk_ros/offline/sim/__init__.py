"""The project's own traffic: the paper's cut-in scenario and a naturalistic multi-lane highway.

Both write recordings in the real highD format (:mod:`reach_risk_ros.offline.highd`); every
recording and bag shipped or tested in this repository is simulated, never real highD data.
"""
