"""Tests of the targets (back ends that read a plan)."""
