# Benchmarks print numbers; tests never time anything.
