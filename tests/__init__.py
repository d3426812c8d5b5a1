"""The test suite, in folders by layer (docs/testing.md)."""
