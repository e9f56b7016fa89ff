"""Tests of the simulator page and ccr view."""
