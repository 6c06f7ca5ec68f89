"""highD-format recordings: reader/writer (:mod:`.reader`) and the road frame (:mod:`.road_frame`).

The real highD dataset is licensed and not shipped; everything in this repository that is in
this format was produced by the project's own simulators (:mod:`reach_risk_ros.offline.sim`).
"""
