"""What the tests share: tool requirements, the C build, SIL processes, C vectors, the
network."""
