"""Tests of the ground station."""
