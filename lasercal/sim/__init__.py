"""Simulation: the ground-truth renderer, rendered data sets, worlds and the closed loop.

``render`` draws what the camera sees with its truth (``render.config`` holds the documented
defaults), ``datasets`` renders seeded data sets from a spec (``lasercal render``), ``worlds``
holds the bundled worlds, ``loop`` drives a robot through a world with the whole pipeline in the
loop (``lasercal simulate``), and ``outputs`` writes a run's files.
"""
