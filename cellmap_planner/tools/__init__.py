"""Tools around the library: the ``cellmap`` CLI, the benchmark suite, DDS on loopback."""
