"""Perception: detect task objects in the overhead RGB-D camera and localize them in each pair's base frame."""
