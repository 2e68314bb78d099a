"""Reading finished runs into tables and figures (compare), the benchmarks (bench), plot settings."""
