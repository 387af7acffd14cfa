"""Feather M4 CAN CircuitPython firmware (copy code.py and rownav_fw.py to the CIRCUITPY drive).

``rownav_fw`` is importable on the host for tests; ``code`` needs CircuitPython modules.
"""
