"""Localization front ends: decoded messages in, one validated ENU state out."""
