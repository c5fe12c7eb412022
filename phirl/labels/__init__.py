"""Progress and preference labels: types, reference-JSON io, simulated annotators."""
