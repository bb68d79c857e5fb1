"""SUMO junction networks: parametric layouts, netconvert builds and road geometry."""
