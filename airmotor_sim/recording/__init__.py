"""Recorded runs: rosbag2 bags (MCAP, written and recovered with rosbags) and loading a
run from a bag or a ``simulate`` CSV, its summary and its figure.

May import: rosbags (bag reading and writing only; summarising a CSV does not import
it), matplotlib (figures only), :mod:`airmotor_sim.interfaces`. Never rclpy.
"""
