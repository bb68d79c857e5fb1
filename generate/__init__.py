"""Scenario sampling (paper section V-A) and SUMO-native scenario files."""
