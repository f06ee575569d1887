"""Simulation: the ground-truth renderer, rendered data sets, worlds and the closed loop.

``render`` draws what the camera sees with its truth (``render.config`` holds the documented
defaults), ``datasets`` renders seeded data sets from a spec (``lasercal render``),
``stripe_image`` and ``stripe_observations`` make analytic stripe data with known centres,
``worlds`` holds the bundled worlds and ``random_worlds`` the benchmark's seeded fields. ``loop``
drives a robot through a world with the whole pipeline in the loop (``lasercal simulate``): its
``sensors`` say what the planner sees each frame, ``collision`` checks the robot's body, and
``outputs`` writes a run's files. ``evaluate`` runs many (world, planner, seed) on Dask
(``lasercal evaluate``), ``metrics`` scores them (BARN's metric, Wilson intervals) and
``eval_folder`` keeps their ``runs.csv`` resumable.
"""
