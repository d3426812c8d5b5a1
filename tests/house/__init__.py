"""Tests of the house layer."""
