"""Tests of the c layer."""
