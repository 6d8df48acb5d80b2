"""Adaptation: performance measures, adaptation laws, learned models and the engine.

Pure numpy/scipy, no pygame. Every equation is written out in
``docs/adaptation.md``; docstrings cite its equation numbers.

- :mod:`adaptation.state`, :mod:`adaptation.engine`: channels and the engine;
- :mod:`adaptation.performance`: kinematic features, dissimilarity, SPARC, normalized metrics;
- :mod:`adaptation.torque_tracking`: torque-tracking challenge and evaluation laws;
- :mod:`adaptation.aan`: assistance as needed across sessions, active constraint;
- :mod:`adaptation.damping`: damping adaptation for mirror training;
- :mod:`adaptation.bls`: Broad Learning System regressor;
- :mod:`adaptation.challenge`: generic challenge-point law.
"""
