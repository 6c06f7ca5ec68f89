"""Offline tools beside the online core: what builds, tests and studies the system, never
what runs in the vehicle.

The simulator (:mod:`.sim`), highD I/O (:mod:`.highd`), bag writing (:mod:`.bagio`), BRS
solving and studies (:mod:`.brs`), predictor training, evaluation and calibration fitting
(:mod:`.predict`), the slow SFRS reference paths (:mod:`.sfrs`), the reproduction of the
paper (:mod:`.reproduce`) and plots. Modules here import :mod:`reach_risk_ros.core`; the core
never imports them (``test/core/test_layers.py``). matplotlib and tqdm belong here only.
"""
