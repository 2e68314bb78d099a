"""Flying suites and scoring them: the policies (agent, ablations, pilot, tour), faithful success,
the off-path and parting measures, and one flight for `fly`."""
