"""Tests of the sil/can layer."""
