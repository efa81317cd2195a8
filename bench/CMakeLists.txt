# Benchmarks land with the stages they measure (capture, reconstruction, editing).
