"""The functional core: geometry, localization assembly, controllers, follower, mux, metrics.

Pure Python + numpy/scipy/pyproj; no I/O, no threads, no wall clock (time is an argument).
"""
