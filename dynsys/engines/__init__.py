"""Engines that run the hybrid system, the scipy baseline and accuracy presets."""
