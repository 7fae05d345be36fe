"""Speed and quality benchmarks; each module defines ``run(args) -> dict`` (see
:mod:`chainscout.simulation.benchmarking`)."""
